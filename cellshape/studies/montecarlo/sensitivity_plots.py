"""Sensitivity figures: one bar chart per analysed output (``sensitivity_<output>.png``).

Sobol: the first-order index S1 and the total index ST of each parameter with their 95%
bootstrap intervals, and the noise share (the random walk's part of one run's variance)
as a dashed line.  Morris: mu* (the mean absolute elementary effect, in the output's
unit per unit range) with its interval, and sigma.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_indices(results: dict, out: str | Path, options=None) -> list[Path]:
    """Write ``sensitivity_<output>.png`` per analysed output (in the formats and dpi of
    `options`, a `plotting.FigureOptions`); return the paths."""
    from ...output.plotting import _save
    from .plots import DPI, _figure

    out = Path(out)
    written = []
    for output, entry in results["outputs"].items():
        if not entry.get("analysed"):
            continue
        names = list(entry["parameters"])
        idx = entry["parameters"]
        y = np.arange(len(names))
        fig = _figure(6.4, 1.2 + 0.5 * len(names))
        ax = fig.subplots()
        if results["method"] == "sobol":
            for shift, key, label in ((-0.2, "S1", "first order S1"), (0.2, "ST", "total ST")):
                ax.barh(y + shift, [idx[n][key] for n in names], height=0.38,
                        xerr=[idx[n][f"{key}_conf"] for n in names], capsize=3, label=label)
            if entry.get("noise_share") is not None:
                ax.axvline(entry["noise_share"], color="k", ls="--", lw=1,
                           label=f"noise share {entry['noise_share']:.2f}")
            ax.set_xlabel("Sobol index (fraction of the variance of one run's output)")
        else:
            ax.barh(y - 0.2, [idx[n]["mu_star"] for n in names], height=0.38,
                    xerr=[idx[n]["mu_star_conf"] for n in names], capsize=3, label="mu*")
            ax.barh(y + 0.2, [idx[n]["sigma"] for n in names], height=0.38, label="sigma")
            ax.set_xlabel("elementary effect (output unit per range)")
        ax.set_yticks(y, names)
        ax.invert_yaxis()
        ax.set_title(f"{results['name']}: {output} ({results['runs']} runs, 95% intervals)",
                     fontsize=9)
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1), fontsize=8, frameon=False)
        written += _save(fig, out / f"sensitivity_{output}.png", options, dpi=DPI)
    return written
