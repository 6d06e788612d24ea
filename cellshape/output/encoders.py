"""Animation files written frame by frame: GIF (`GifStream`, one palette), WebP and APNG."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .frames import TRANSPARENT


class GifStream:
    """An animated GIF written frame by frame (Pillow's encoder), one global palette.

    Quantising and LZW-encoding a frame (Pillow, which releases the GIL) run in a worker
    thread while the next frame is drawn; at most two frames wait, so memory stays bounded.
    """

    def __init__(self, path: Path, fps: float, palette: np.ndarray, whole: bool = True,
                 full_first: bool | None = None):
        """`whole`: write the GIF header and trailer (False: a fragment, frames only);
        `full_first`: store the first frame whole (default: when `whole`)."""
        from concurrent.futures import ThreadPoolExecutor

        from PIL import Image

        self.path, self.fps = path, fps
        self._pal = Image.new("P", (1, 1))
        flat = palette.reshape(-1).tolist()
        self._pal.putpalette(flat + [0] * (768 - len(flat)))
        self._fh = _create(self.path)
        self._pool = ThreadPoolExecutor(max_workers=1)
        self._pending = []
        self._header = not whole
        self.whole = whole
        self.full_first = whole if full_first is None else full_first
        self.frames = 0
        self._last = None                 # (offset, palette indices) of the previous frame

    @staticmethod
    def header(size: tuple[int, int], palette: np.ndarray) -> list[bytes]:
        """The GIF header (global palette, loop forever) of frames of `size` (w, h)."""
        from PIL import GifImagePlugin, Image

        im = Image.new("P", size)
        flat = palette.reshape(-1).tolist()
        im.putpalette(flat + [0] * (768 - len(flat)))
        return GifImagePlugin.getheader(im, info={"loop": 0, "duration": 1})[0]

    def _encode(self, im, offset=(0, 0)) -> list[bytes]:
        from PIL import GifImagePlugin, Image

        blocks = []
        if not self._header:
            blocks += self.header(im.size, np.asarray(self._pal.getpalette()[:768], np.uint8))
            self._header = True
        return blocks + GifImagePlugin.getdata(im, offset, duration=round(1000 / self.fps),
                                               transparency=TRANSPARENT, disposal=1)

    def add(self, index: np.ndarray, offset: tuple[int, int] = (0, 0)) -> None:
        """Queue a frame: (h, w) uint8 palette indices placed at `offset` (left, top) px
        (`FrameRenderer.gif_frame`; a part of the canvas: the rest stays as the frame
        before)."""
        from PIL import Image

        index = np.array(index, dtype=np.uint8)          # a copy: the caller's is reused
        unchanged = self._unchanged(index, offset)
        self._last = (offset, index.copy())
        if unchanged is not None:         # smaller and ~25% quicker to encode
            index[unchanged] = TRANSPARENT
        im = Image.fromarray(index, "P")
        self._pending.append(self._pool.submit(self._encode, im, offset))
        while len(self._pending) > 2:
            self._write(self._pending.pop(0))
        self.frames += 1

    def _unchanged(self, index: np.ndarray, offset: tuple[int, int]) -> np.ndarray | None:
        """Where the frame `index` at `offset` equals the previous frame of this stream
        (None: no previous frame covers it); those pixels are stored as `TRANSPARENT`."""
        if self._last is None:
            return None
        (left0, top0), prev = self._last
        r, c = offset[1] - top0, offset[0] - left0
        h, w = index.shape
        if r < 0 or c < 0 or r + h > prev.shape[0] or c + w > prev.shape[1]:
            return None
        return prev[r:r + h, c:c + w] == index

    def _write(self, future) -> None:
        for block in future.result():
            self._fh.write(block)

    def close(self) -> None:
        try:
            for future in self._pending:
                self._write(future)
            self._pending.clear()
            if self.whole:
                self._fh.write(b";")
            self._fh.flush()
            os.fsync(self._fh.fileno())
        finally:
            self._pool.shutdown()
            self._fh.close()


class _PillowAll:
    """WebP / APNG through Pillow (frames kept as palette-free images until the end)."""

    def __init__(self, path: Path, fps: float, fmt: str):
        self.path, self.fps, self.fmt, self.images, self.frames = path, fps, fmt, [], 0

    def add(self, rgba: np.ndarray) -> None:
        from PIL import Image

        self.images.append(Image.fromarray(rgba, "RGBA").convert("RGB"))
        self.frames += 1

    def close(self) -> None:
        if self.images:
            extra = {"lossless": False, "quality": 90} if self.fmt == "WEBP" else {}
            with _create(self.path) as fh:
                self.images[0].save(fh, format=self.fmt, save_all=True,
                                    append_images=self.images[1:],
                                    duration=round(1000 / self.fps), loop=0, **extra)


def _create(path: Path):
    """A new binary file at `path`: a file or symlink there is replaced, never followed."""
    from .manifest import create_new

    return os.fdopen(create_new(path), "wb")
