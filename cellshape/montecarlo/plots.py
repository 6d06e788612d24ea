"""Monte Carlo figures (Figs 7.14-7.15 and the tolerance sensitivity); after a run only."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..stats import wilson_interval
from .store import SAMPLES_FILE, read_samples
from .summary import _by_variant, _durations, _ok

if TYPE_CHECKING:
    from .spec import MonteCarlo


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_phase3(summary: dict, path: str | Path, experiment: dict | None = None) -> Path:
    """Fig 7.14: P(phase 3) per variant with its 95% Wilson interval and n.

    experiment : optional ``{"p": float, "error": float | None, "label": str,
    "source": str}`` drawn beside the model (Mak et al. 2013 values from a cited data
    file; None: the plot says that no experimental value was given).
    """
    plt = _pyplot()
    names = [v for v, e in summary["variants"].items() if e.get("p_phase3") is not None]
    p = [summary["variants"][v]["p_phase3"] for v in names]
    n = [summary["variants"][v]["n"] for v in names]
    lo, hi = np.array([wilson_interval(round(pi * ni), ni) for pi, ni in zip(p, n)]).reshape(-1, 2).T
    tols = {summary["variants"][v]["tolerance"] for v in names}
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(names))
    ax.bar(x, p, yerr=[np.asarray(p) - lo, hi - np.asarray(p)], capsize=4, color="tab:blue",
           label="model (95% Wilson interval)")
    for xi, ni, top in zip(x, n, hi):
        ax.annotate(f"n = {ni}", (xi, min(top + 0.02, 0.93)), ha="center", fontsize=7)
    labels = list(names)
    if experiment is not None:
        ax.bar(len(names), experiment["p"], yerr=experiment.get("error"), capsize=4,
               color="tab:gray", hatch="//", label=experiment.get("source", "experiment"))
        labels.append(experiment.get("label", "experiment"))
    else:
        ax.text(0.99, 0.97, "experiment: no data file given", transform=ax.transAxes,
                ha="right", va="top", fontsize=8, color="gray")
    ax.set_xticks(np.arange(len(labels)), labels, rotation=20)
    ax.set_ylabel("P(phase 3)")
    ax.set_ylim(0, 1)
    tol = ", ".join("drawn" if t is None else f"{t:g} um" for t in sorted(tols, key=str))
    ax.set_title(f"{summary['name']}: probability of phase 3 (tolerance {tol})")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_durations(durations: dict[str, dict[str, list[float]]], path: str | Path,
                   title: str = "") -> Path:
    """Fig 7.15: box plots of the phase durations (min), one panel per phase.

    durations : {variant: {"1": [...], ..., "4": [...]}}.
    """
    plt = _pyplot()
    names = list(durations)
    fig, axes = plt.subplots(1, 4, figsize=(13, 4), sharey=False)
    for ax, ph in zip(axes, ("1", "2", "3", "4")):
        data = [durations[v][ph] for v in names]
        keep = [i for i, d in enumerate(data) if d]
        if keep:
            ax.boxplot([data[i] for i in keep], positions=[i + 1 for i in keep])
        for i, d in enumerate(data):              # the number of samples of each box
            ax.annotate(f"n = {len(d)}", (i + 1, 1.0), xycoords=("data", "axes fraction"),
                        xytext=(0, -10), textcoords="offset points", ha="center", fontsize=7)
        ax.set_xticks(np.arange(1, len(names) + 1), names, rotation=30, fontsize=8)
        ax.set_title(f"phase {ph}")
        ax.set_ylabel("duration (min)")
        ax.grid(alpha=0.3)
    fig.suptitle(title or "phase durations")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_tolerance(summary: dict, path: str | Path) -> Path:
    """P(phase 3) against the fall-back tolerance (um), 95% Wilson band, per variant."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for v, e in summary["variants"].items():
        curve = e.get("phase3_vs_tolerance")
        if not curve:
            continue
        t, p = (np.asarray(curve[k], float) for k in ("tolerance", "p"))
        lo, hi = np.array([wilson_interval(round(pi * curve["n"]), curve["n"]) for pi in p]).reshape(-1, 2).T
        line, = ax.plot(t, p, "o-", label=f"{v} (n = {curve['n']})")
        ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.2)
    for t in {e.get("tolerance") for e in summary["variants"].values()} - {None}:
        ax.axvline(t, color="gray", ls="--", lw=1)
        ax.annotate(f"scenario tolerance {t:g} um", (t, 0.95), fontsize=7, color="gray",
                    xytext=(3, 0), textcoords="offset points")
    ax.set_xlabel("fall-back tolerance (um)")
    ax.set_ylabel("P(phase 3)")
    ax.set_ylim(0, 1)
    ax.set_title(f"{summary['name']}: sensitivity of P(phase 3) to the tolerance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_plots(mc: MonteCarlo, summary: dict, out: Path, samples: int,
                experiment: dict | None = None) -> list[Path]:
    """The three figures, for the variants with phase outputs."""
    written = []
    if any(e.get("p_phase3") is not None for e in summary["variants"].values()):
        written.append(plot_phase3(summary, out / "phase3_probability.png", experiment))
    if any("phase3_vs_tolerance" in e for e in summary["variants"].values()):
        written.append(plot_tolerance(summary, out / "phase3_tolerance.png"))
    if "phase_durations" in mc.outputs:
        grouped = _by_variant(mc, read_samples(out / SAMPLES_FILE, variants=mc.fingerprints,
                                              root_seed=mc.seed), samples)
        durations = {}
        for v, recs in grouped.items():
            ok = [r for r in recs if _ok(r)]
            if not ok:
                continue
            chosen, _ = _durations(ok)
            durations[v] = {ph: [d for d in ((r["outputs"]["phase_durations"] or {}).get(ph)
                                             for r in chosen) if d is not None]
                            for ph in ("1", "2", "3", "4")}
        if durations:
            written.append(plot_durations(durations, out / "phase_durations.png",
                                          f"{mc.name}: phase durations"))
    if mc.sweep:
        from .sweep_plots import plot_sweep

        written += plot_sweep(summary, out)
    return written

