"""P(phase 3) and phase durations against the barrier length and the barrier index.

    python3 validation/mak2013/barriers.py RESULTS_DIR [--out DIR]

RESULTS_DIR is the output directory of
``cellshape montecarlo scenarios/mak2013_barriers.yaml`` (its summary.json; variants
``snb<L>_w<W>`` with one SNB of length L um and width W um, and ``periodic4*``, four SNB10
in series).  Writes into DIR (default RESULTS_DIR):

* ``barrier_length.png``: P(phase 3) with its 95% Wilson interval and the mean phase
  durations (min) against the SNB length (um), one line per SNB width;
* ``barrier_index.png``: the same against the barrier index 0-3 of the periodic device;
* ``barriers.md``: the numbers of both, n stated with every probability.

P(phase 3) at a barrier is over the samples whose front reached it; the durations are over
the samples whose stretch of that barrier is complete (cellshape.studies.montecarlo.summary).
"""
from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PHASES = ("1", "2", "3", "4")
NAME = re.compile(r"^snb(\d+)_w(\d+(?:_\d+)?)$")


def _fmt(x, digits=2):
    return "-" if x is None else f"{x:.{digits}f}"


def by_length(summary: dict) -> dict[float, list[tuple[float, dict]]]:
    """{width (um): [(length (um), barrier-0 entry), ...] sorted by length}."""
    out: dict[float, list] = {}
    for name, entry in summary["variants"].items():
        m = NAME.match(name)
        if not m or not entry.get("barriers"):
            continue
        length, width = float(m.group(1)), float(m.group(2).replace("_", "."))
        out.setdefault(width, []).append((length, entry["barriers"][0]))
    return {w: sorted(v, key=lambda lv: lv[0]) for w, v in sorted(out.items())}


def _panels(xs_sets, xlabel, title, path):
    """xs_sets: [(label, xs, entries)], two panels: P(phase 3) and mean durations."""
    fig, (ax_p, ax_d) = plt.subplots(1, 2, figsize=(10, 4))
    for label, xs, entries in xs_sets:
        p = [e["p_phase3"] for e in entries]
        lo = [e["p_phase3"] - e["wilson_95"][0] for e in entries]
        hi = [e["wilson_95"][1] - e["p_phase3"] for e in entries]
        n = [e["n_reached"] for e in entries]
        ax_p.errorbar(xs, p, yerr=[lo, hi], marker="o", capsize=3,
                      label=f"{label} (n = {min(n)}-{max(n)})")
        for k, ph in enumerate(PHASES):
            ax_d.plot(xs, [e["phase_durations"][ph]["mean"] for e in entries],
                      marker="os^v"[k], ls=["-", "--", ":", "-."][k % 4],
                      label=f"phase {ph}, {label}")
    ax_p.set_ylim(-0.02, 1.02)
    ax_p.set_xlabel(xlabel)
    ax_p.set_ylabel("P(phase 3) (-), 95% Wilson interval")
    ax_p.legend(fontsize=7)
    ax_d.set_xlabel(xlabel)
    ax_d.set_ylabel("mean phase duration (min)")
    ax_d.legend(fontsize=6, ncol=2)
    for ax in (ax_p, ax_d):
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    res = Path(args.results)
    out = Path(args.out) if args.out else res
    out.mkdir(parents=True, exist_ok=True)
    summary = json.loads((res / "summary.json").read_text())
    tol = next(iter(summary["variants"].values()))["tolerance"]
    lines = [f"# Barriers: {summary['name']}", "",
             f"Monte Carlo `{summary['source']}`, {summary['samples']} samples per variant, "
             f"fall-back tolerance {tol} um.  P(phase 3) with its 95% Wilson interval over the "
             "samples that reached the barrier; mean phase durations (min) over the samples "
             "through it.", ""]
    lengths = by_length(summary)
    if lengths:
        _panels([(f"width {w:g} um", [lv[0] for lv in v], [lv[1] for lv in v])
                 for w, v in lengths.items()], "SNB length (um)",
                f"{summary['name']}: one SNB between two LCs", out / "barrier_length.png")
        lines += ["## Against the barrier length", "",
                  "| width (um) | length (um) | n | P(phase 3) | 95% Wilson | "
                  + " | ".join(f"phase {p} (min)" for p in PHASES) + " |",
                  "|---|---|---|---|---|" + "---|" * len(PHASES)]
        for w, v in lengths.items():
            for length, e in v:
                lines.append(f"| {w:g} | {length:g} | {e['n_reached']} | {_fmt(e['p_phase3'])} | "
                             f"[{_fmt(e['wilson_95'][0])}, {_fmt(e['wilson_95'][1])}] | "
                             + " | ".join(_fmt(e["phase_durations"][p]["mean"]) for p in PHASES)
                             + " |")
        lines.append("")
    periodic = [(name, v) for name, v in summary["variants"].items()
                if name.startswith("periodic") and v.get("barriers")]
    if periodic:
        _panels([(name, [b["barrier"] for b in v["barriers"]], v["barriers"]) for name, v in periodic],
                "barrier index (-)", f"{summary['name']}: periodic device, four SNB10 in series",
                out / "barrier_index.png")
        lines += ["## Against the barrier index (periodic device, four SNB10)", "",
                  "| variant | barrier | n | P(phase 3) | 95% Wilson | "
                  + " | ".join(f"phase {p} (min)" for p in PHASES) + " |",
                  "|---|---|---|---|---|" + "---|" * len(PHASES)]
        for name, v in periodic:
            for b in v["barriers"]:
                lines.append(f"| {name} | {b['barrier']} | {b['n_reached']} | {_fmt(b['p_phase3'])} | "
                             f"[{_fmt(b['wilson_95'][0])}, {_fmt(b['wilson_95'][1])}] | "
                             + " | ".join(_fmt(b["phase_durations"][p]["mean"]) for p in PHASES)
                             + " |")
        lines += ["", "Phase 1 of barrier b > 0 runs from the front entering the LC after "
                  "barrier b-1 to the front reaching barrier b (it overlaps phase 4 of "
                  "barrier b-1); phase 4 of the last barrier is short because its LC is 20 um.  "
                  "Under chemotaxis the drive beta |grad c| / (|grad c| + gamma) grows as the cell "
                  "nears the source at the device's exit, so a trend against the barrier index "
                  "mixes the passages with the approach to the source; a fixed-velocity variant "
                  "(V = 10) has the same drive at every barrier.", ""]
    (out / "barriers.md").write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {out / 'barriers.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
