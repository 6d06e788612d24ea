"""Coverage of the calibration's credible intervals (simulation-based calibration, Talts
et al. 2018): draw true parameters from the prior, simulate a data set at each, calibrate
each through `cellshape.studies.calibration.run` (the code path of `cellshape calibrate`), and
count how often the 50% and 90% intervals hold the truth; with calibrated posteriors the
counts are Binomial(n, 0.5) and Binomial(n, 0.9), and each truth's posterior quantile is
uniform on [0, 1].

    python3 validation/calibration/coverage_study.py --datasets 20 --workers 2 \
        --out validation/calibration/results/coverage

The calibration file is coverage.yaml (its priors, budget and transits per particle);
data set k has `transits_per_particle` observed transits (as many as each particle
simulates, so the ABC posterior is that of the data) at parameters drawn from the prior
with the seed (root, k).  Re-running resumes: finished data sets are kept.
"""
import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np
import yaml

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--file", default=str(HERE / "coverage.yaml"))
    p.add_argument("--datasets", type=int, default=20)
    p.add_argument("--seed", type=int, default=2018, help="root seed of the true values and data")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", default=str(HERE / "results" / "coverage"))
    args = p.parse_args(argv)

    from scipy import stats

    from cellshape.studies import calibration
    from cellshape.scenario import yamlfile
    from cellshape.studies.calibration.spec import scipy_rv

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    raw = yamlfile.read(Path(args.file))
    template = calibration.load(args.file)
    keys = list(template.priors)
    from cellshape.studies.montecarlo.execution import _open_client

    client, cluster, _ = _open_client(args.workers, None)   # one cluster for every data set
    results = []
    try:
        for k in range(args.datasets):
            d = out / f"dataset{k:02d}"
            if (d / "calibration" / "summary.json").is_file():
                results.append(_entry(k, calibration.read_summary(d / "calibration"), keys))
                continue
            d.mkdir(parents=True, exist_ok=True)
            rng = np.random.default_rng(np.random.SeedSequence(args.seed, spawn_key=(k,)))
            truth = {key: float(scipy_rv(template.priors[key]).ppf(rng.uniform()))
                     for key in keys}
            cal_raw = dict(raw, observed="observed.csv", truth=truth,
                           base=os.path.relpath((Path(args.file).parent / raw["base"]).resolve(), d),
                           seed=int(raw["seed"]) * 1000 + k, name=f"coverage{k:02d}")
            (d / "calibration.yaml").write_text(yaml.safe_dump(cal_raw, sort_keys=False))
            calibration.synthesise(d / "calibration.yaml", truth, template.transits_per_particle,
                                   args.seed * 1000 + k, d / "observed.csv")
            summary = calibration.run(calibration.load(d / "calibration.yaml"), d / "calibration",
                                      scheduler=cluster.scheduler_address, progress=False)
            results.append(_entry(k, summary, keys))
            e = results[-1]
            print(f"data set {k}: " + "; ".join(
                f"{key} truth {e[key]['truth']:.3g}, 90% [{e[key]['ci90'][0]:.3g}, "
                f"{e[key]['ci90'][1]:.3g}], quantile {e[key]['quantile']:.2f}" for key in keys),
                flush=True)
    finally:
        client.close()
        cluster.close()
    n = len(results)
    report = {"file": str(Path(args.file).name), "datasets": n, "seed": args.seed,
              "transits_per_data_set": template.transits_per_particle,
              "transits_per_particle": template.transits_per_particle,
              "population": template.population, "max_populations": template.max_populations,
              "parameters": {}, "datasets_detail": results}
    for level in (0.5, 0.9):
        lo, hi = stats.binom.interval(0.95, n, level)
        report[f"binomial_95_band_{int(level * 100)}"] = [int(lo), int(hi)]
    for key in keys:
        in50 = sum(r[key]["in_ci50"] for r in results)
        in90 = sum(r[key]["in_ci90"] for r in results)
        q = np.array([r[key]["quantile"] for r in results])
        b50, b90 = report["binomial_95_band_50"], report["binomial_95_band_90"]
        report["parameters"][key] = {
            "in_ci50": in50, "in_ci90": in90, "fraction_ci50": in50 / n, "fraction_ci90": in90 / n,
            "ci50_within_band": b50[0] <= in50 <= b50[1], "ci90_within_band": b90[0] <= in90 <= b90[1],
            "quantile_ks_pvalue": float(stats.kstest(q, "uniform").pvalue),
            "mean_ci90_over_prior_width": float(np.mean([r[key]["ci90_width"] for r in results]))}
    (out / "coverage.json").write_text(json.dumps(report, indent=1))
    _plot(report, keys, out / "coverage.png")
    for key, e in report["parameters"].items():
        print(f"{key}: 50% intervals hold the truth in {e['in_ci50']}/{n} (band "
              f"{report['binomial_95_band_50']}), 90% in {e['in_ci90']}/{n} (band "
              f"{report['binomial_95_band_90']}); KS p of the quantiles {e['quantile_ks_pvalue']:.2f}")
    return 0


def _entry(k: int, summary: dict, keys) -> dict:
    e = {"dataset": k, "populations": len(summary["populations"]),
         "parameter_sets": summary["simulations"]["parameter_sets"], "status": summary["status"]}
    for key in keys:
        p = summary["parameters"][key]
        e[key] = {"truth": p["truth"], "ci50": p["ci50"], "ci90": p["ci90"], "median": p["median"],
                  "in_ci50": p["truth_in_ci50"], "in_ci90": p["truth_in_ci90"],
                  "quantile": p["truth_quantile"], "ci90_width": p["ci90_over_prior_width"]}
    return e


def _plot(report: dict, keys, path: Path) -> None:
    from cellshape.output.plotting import _figure

    fig = _figure(4.2 * len(keys), 3.4, layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(keys)))
    n = report["datasets"]
    for ax, key in zip(axes, keys):
        q = [r[key]["quantile"] for r in report["datasets_detail"]]
        ax.hist(q, bins=5, range=(0, 1), color="tab:blue", alpha=0.6, edgecolor="k")
        ax.axhline(n / 5, color="k", ls="--", lw=0.8, label="uniform (calibrated)")
        e = report["parameters"][key]
        ax.set_title(f"{key}\n50%: {e['in_ci50']}/{n}, 90%: {e['in_ci90']}/{n}", fontsize=9)
        ax.set_xlabel("posterior quantile of the true value", fontsize=8)
        ax.set_ylabel("data sets", fontsize=8)
        ax.legend(fontsize=7, frameon=False)
    fig.suptitle(f"coverage over {n} data sets drawn from the prior", fontsize=9)
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
