"""Sweep figures: each summarised quantity against the swept parameter(s), with intervals.

One swept key: a line per variant of the file, the quantity against the key's values
(P(phase 3) with its 95% Wilson interval; a phase duration or another output as the
median with the quartiles).  Two swept keys: a heat map per variant (the value in each
cell of the grid, n beneath it).  Three or more keys: no figure (the table in
summary.json holds every point).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...output.plotting import _figure as _plain_figure

#: Axis labels (with units) of the quantities a sweep plot can show.
LABELS = {"p_phase3": "P(phase 3)", "phase_duration": "phase {} duration (min)",
          "csi_min": "lowest cell shape index 4 pi A / L^2 (1)",
          "csi": "final cell shape index 4 pi A / L^2 (1)",
          "area_ratio": "area / initial area (1)", "area": "area (um^2)",
          "barriers_passed": "barriers passed", "differentiation_weight": "differentiation weight",
          "max_fallback": "largest fall-back (um)", "hertz_load_max_kpa_um": "peak Hertz load (kPa um)",
          "wall_stress_max_kpa": "peak wall stress (kPa)", "wound_area_ratio": "wound area ratio (1)",
          "steps": "steps", "t_end": "end time (min)"}


def quantities(summary: dict) -> dict[str, tuple[str, object]]:
    """{file stem: (axis label, getter(entry) -> (value, low, high) or None)} of every
    quantity the summary has for its points."""
    entries = list(summary["variants"].values())
    out: dict[str, tuple[str, object]] = {}

    def have(getter) -> bool:
        return any(getter(e) is not None for e in entries)

    def p3(e):
        if e.get("p_phase3") is None:
            return None
        lo, hi = e.get("wilson_95") or (None, None)
        return e["p_phase3"], lo, hi

    def median(stats):
        if not stats or stats.get("median") is None:
            return None
        return stats["median"], stats["q1"], stats["q3"]

    if have(p3):
        out["p_phase3"] = (LABELS["p_phase3"], p3)
    for ph in ("1", "2", "3", "4"):
        get = (lambda ph: lambda e: median((e.get("phase_durations") or {}).get(ph)))(ph)
        if have(get):
            out[f"phase{ph}_duration"] = (LABELS["phase_duration"].format(ph), get)
    for key in sorted({k for e in entries for k in e.get("outputs") or {}}):
        get = (lambda key: lambda e: median((e.get("outputs") or {}).get(key)))(key)
        if have(get):
            out[key] = (LABELS.get(key, key), get)
    cells = {k: max(len(e.get("cell_outputs", {}).get(k, [])) for e in entries)
             for e in entries for k in e.get("cell_outputs") or {}}
    for key in sorted(cells):
        for c in range(cells[key]):
            get = (lambda key, c: lambda e: median(
                (e.get("cell_outputs", {}).get(key) or [None] * (c + 1))[c]
                if c < len(e.get("cell_outputs", {}).get(key) or []) else None))(key, c)
            if have(get):
                out[f"{key}_cell{c}"] = (f"cell {c}: {LABELS.get(key, key)}", get)
    return out


def _points(summary: dict) -> dict[str, list[tuple[dict, dict]]]:
    """{variant of the file: [(point, entry)]} in the file's order."""
    groups: dict[str, list] = {g: [] for g in summary["sweep"]["groups"]}
    for entry in summary["variants"].values():
        if "point" in entry:
            groups.setdefault(entry.get("group", ""), []).append((entry["point"], entry))
    return groups


def _numeric(values: list) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _figure(w: float, h: float):
    return _plain_figure(w, h, layout="constrained")


def plot_sweep(summary: dict, out: str | Path, options=None, dpi: float = 120) -> list[Path]:
    """Write ``sweep_<quantity>.png`` for every quantity (in the formats and dpi of
    `options`, a `plotting.FigureOptions`; `dpi` when it gives none); return the paths."""
    from ...output.plotting import _save

    sweep = summary.get("sweep")
    if not sweep or len(sweep["keys"]) > 2:
        return []
    out = Path(out)
    groups = _points(summary)
    keys = sweep["keys"]
    written = []
    for stem, (label, get) in quantities(summary).items():
        if len(keys) == 1:
            fig = _line(keys[0], sweep["values"][keys[0]], groups, label, get)
        else:
            fig = _heat(keys, sweep["values"], groups, label, get)
        written += _save(fig, out / f"sweep_{stem}.png", options, dpi=dpi)
    return written


def _line(key: str, values: list, groups: dict, label: str, get):
    fig = _figure(6.4, 4.2)
    ax = fig.subplots()
    numeric = _numeric(values)
    where = {json_key(v): (v if numeric else i) for i, v in enumerate(values)}
    for g, items in groups.items():
        rows = sorted((where[json_key(p[key])], get(e), e.get("n")) for p, e in items
                      if get(e) is not None)
        if not rows:
            continue
        x = np.array([r[0] for r in rows], float)
        y, lo, hi = (np.array([r[1][j] for r in rows], float) for j in range(3))
        ax.errorbar(x, y, yerr=[y - lo, hi - y], marker="o", capsize=3,
                    label=None if len(groups) == 1 else g)
        for xi, yi, n in zip(x, y, (r[2] for r in rows)):
            ax.annotate(f"n = {n}", (xi, yi), textcoords="offset points", xytext=(4, 4),
                        fontsize=7)
    if not numeric:
        ax.set_xticks(range(len(values)), [str(v) for v in values])
    ax.set_xlabel(axis_label(key))
    ax.set_ylabel(label)
    ax.set_title("median and quartiles" if "P(phase 3)" not in label
                 else "P(phase 3) and its 95% Wilson interval", fontsize=9)
    if len(groups) > 1:
        ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8, frameon=False)
    return fig


def _heat(keys: list, values: dict, groups: dict, label: str, get):
    kx, ky = keys
    xs, ys = values[kx], values[ky]
    fig = _figure(4.6 * len(groups) + 1, 4.2)
    axes = fig.subplots(1, len(groups), squeeze=False)
    for ax, (g, items) in zip(axes[0], groups.items()):
        grid = np.full((len(ys), len(xs)), np.nan)
        counts = np.zeros_like(grid, dtype=int)
        for p, e in items:
            v = get(e)
            if v is None:
                continue
            i, j = ys.index(p[ky]), xs.index(p[kx])
            grid[i, j], counts[i, j] = v[0], e.get("n") or 0
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [str(v) for v in xs])
        ax.set_yticks(range(len(ys)), [str(v) for v in ys])
        ax.set_xlabel(axis_label(kx))
        ax.set_ylabel(axis_label(ky))
        if len(groups) > 1:
            ax.set_title(g, fontsize=9)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.3g}\nn = {counts[i, j]}", ha="center",
                            va="center", fontsize=7, color="w")
        fig.colorbar(image, ax=ax, label=label)
    return fig


def axis_label(key: str) -> str:
    """A scenario key path with its unit from the schema (``cells[0].E_c (1/min)``)."""
    import dataclasses
    import typing

    from ...scenario import keypath
    from ...scenario.schema import Scenario

    cls, unit = Scenario, None
    for part in keypath.parse(key, "sweep"):
        if isinstance(part, int) or not dataclasses.is_dataclass(cls):
            continue
        fields = {f.name: f for f in dataclasses.fields(cls)}
        if part not in fields:
            return key
        unit = fields[part].metadata.get("unit")
        hint = typing.get_type_hints(cls)[part]
        args = [a for a in typing.get_args(hint) if dataclasses.is_dataclass(a)]
        cls = args[0] if args else hint
    return f"{key} ({'1' if unit == '-' else unit})" if unit else key


def json_key(value) -> str:
    import json

    return json.dumps(value, sort_keys=True)
