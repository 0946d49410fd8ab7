"""The tables of ``benchmarks/physics_options.py``'s closed-loop ensembles: paired differences with BCa CIs, the
ANFIS-MPC verdict per model, CPU time, the tests' bounds against the ensembles, and a one-line summary per cell."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from physics_ensemble import METRICS, SENSITIVITY, cells, job_key, read_store


def _ci(x: np.ndarray, rng_seed: int = 0) -> tuple[float, float]:
    from scipy.stats import bootstrap

    if np.ptp(x) == 0.0:
        return float(x[0]), float(x[0])
    res = bootstrap(
        (x,), np.mean, confidence_level=0.95, n_resamples=9999, method="BCa", rng=np.random.default_rng(rng_seed)
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _values(rows: dict, variant: str, cell: tuple, seeds: list, metric: str | None = None) -> list:
    """The metric (or the whole metrics dict) of every seed of ``variant`` in ``cell`` that the store holds."""
    found = [rows[job_key(variant, *cell, i)]["metrics"] for i in seeds if job_key(variant, *cell, i) in rows]
    return found if metric is None else [m[metric] for m in found]


def _label(path: str, controller: str, dist: str) -> str:
    return f"{path} {controller} {'push' if dist == 'paper' else 'no push'}"


def _print_differences(rows: dict, base: str, other: str, seeds: list, threshold: float) -> None:
    print(
        f"\n{'cell':34s} {'metric':9s} {'n':>3s} {base + ' mean [CI]':>22s} {other + ' mean [CI]':>22s} "
        f"{other + ' - ' + base + ' [CI]':>26s} {'relative [CI]':>20s}  matters"
    )
    for path, controller, dist in cells():
        pairs = [
            (rows.get(job_key(base, path, controller, dist, i)), rows.get(job_key(other, path, controller, dist, i)))
            for i in seeds
        ]
        pairs = [(a, b) for a, b in pairs if a and b]
        if not pairs:
            continue
        cell = _label(path, controller, dist)
        for metric in METRICS:
            a = np.array([p[0]["metrics"][metric] for p in pairs])
            b = np.array([p[1]["metrics"][metric] for p in pairs])
            d = b - a
            la, ha = _ci(a)
            lb, hb = _ci(b)
            ld, hd = _ci(d)
            m0 = a.mean()
            matters = (ld > 0 or hd < 0) and abs(d.mean()) >= threshold * abs(m0)
            print(
                f"{cell:34s} {metric:9s} {len(d):3d} {a.mean():7.3f} [{la:6.3f},{ha:6.3f}] {b.mean():7.3f} "
                f"[{lb:6.3f},{hb:6.3f}] "
                f"{d.mean():+8.3f} [{ld:+7.3f},{hd:+7.3f}] {d.mean() / m0:+6.1%} "
                f"[{ld / m0:+6.1%},{hd / m0:+6.1%}]  "
                f"{'YES' if matters else 'no'}"
            )


def _print_verdicts(rows: dict, base: str, other: str, seeds: list) -> None:
    """The paper's verdict on each model: ANFIS-MPC vs fixed-q MPC, optimisation ratio of the means."""
    print("\nANFIS-MPC vs MPC on each model: P_or = (mpc - anfis) / mpc of the ensemble means")
    print(f"{'path / push':22s} {'metric':9s} {base:>8s} {other:>8s}")
    for path in ("circle", "infinity"):
        for dist in ("paper", "none"):
            for metric in METRICS:
                por = []
                for v in (base, other):
                    an = _values(rows, v, (path, "anfis-mpc", dist), seeds, metric)
                    mp = _values(rows, v, (path, "mpc", dist), seeds, metric)
                    por.append((np.mean(mp) - np.mean(an)) / np.mean(mp) if an and mp else np.nan)
                print(
                    f"{path + (' push' if dist == 'paper' else ' no push'):22s} {metric:9s} {por[0]:+8.1%} "
                    f"{por[1]:+8.1%}"
                )


def _print_cpu_and_bounds(rows: dict, base: str, other: str, seeds: list) -> None:
    cpu = {v: np.array([r["cpu_s"] for r in rows.values() if r["variant"] == v]) for v in (base, other)}
    paired = [
        (rows[job_key(base, *c, i)]["cpu_s"], rows[job_key(other, *c, i)]["cpu_s"])
        for c in cells()
        for i in seeds
        if job_key(base, *c, i) in rows and job_key(other, *c, i) in rows
    ]
    ratio = np.array([a / b for a, b in paired])
    print(
        f"\nCPU per rollout (whole CLI process): {base} {cpu[base].mean():.2f} s, {other} "
        f"{cpu[other].mean():.2f} s; "
        f"paired ratio {base}/{other} median {np.median(ratio):.2f} [IQR "
        f"{np.percentile(ratio, 25):.2f}-{np.percentile(ratio, 75):.2f}]"
    )
    print("tests/test_tracking.py bounds (single runs) against the ensembles: share of seeds beyond the bound")
    for cell, bounds in {
        ("circle", "mpc", "none"): {"dl_peak": 5.5, "dl_rms": 2.4, "dphi_peak": 4.0},
        ("circle", "anfis-mpc", "paper"): {"dl_peak": 6.0},
        ("infinity", "anfis-mpc", "paper"): {"dl_peak": 6.0},
    }.items():
        for metric, bound in bounds.items():
            share = []
            for v in (base, other):
                x = np.array(_values(rows, v, cell, seeds, metric))
                share.append(f"{v} {np.mean(x > bound):.0%} (max {x.max():.2f})" if len(x) else f"{v} -")
            print(f"  {_label(*cell)} {metric} < {bound}: {', '.join(share)}")
    print(f"worst case over the ensemble (for the test bounds), {other}:")

    def fmt(vs):
        return " ".join(f"{m} {max(v[m] for v in vs):.2f}" for m in METRICS)

    for cell in cells():
        vals, base_vals = _values(rows, other, cell, seeds), _values(rows, base, cell, seeds)
        print(f"  {_label(*cell)}: max {other}: {fmt(vals)} | max {base}: {fmt(base_vals)}")


def print_ensemble(store: Path, variants: list[str], threshold: float) -> None:
    rows = read_store(store)
    if not rows:
        print(f"no ensemble results in {store}")
        return
    base, others = variants[0], variants[1:]
    versions = sorted({(r["mujoco"], r["python"]) for r in rows.values()})
    seeds = sorted({r["seed"] for r in rows.values()})
    print(f"\nclosed-loop ensembles from {store} (mujoco, python: {versions}); paired seeds, 95 % BCa bootstrap CIs")
    print(f"'matters' = the paired CI excludes 0 and |mean difference| >= {threshold:.0%} of the {base} mean")
    for other in others:
        _print_differences(rows, base, other, seeds, threshold)
        _print_verdicts(rows, base, other, seeds)
        if other not in SENSITIVITY:  # in-process runs: no CLI CPU time; the worst cases are the shipped models'
            _print_cpu_and_bounds(rows, base, other, seeds)


def print_summary(store: Path, variants: list[str], threshold: float) -> None:
    """One line per cell and metric: the paired relative difference to the baseline, per variant."""
    rows = read_store(store)
    base, others = variants[0], [v for v in variants[1:] if any(r["variant"] == v for r in rows.values())]
    seeds = sorted({r["seed"] for r in rows.values()})
    print(
        f"\nsummary: paired (variant - {base}) / {base} mean, 95 % BCa CI; * = matters (CI excludes 0 and >= "
        f"{threshold:.0%})"
    )
    print(f"{'cell':28s} {'metric':9s} {base + ' mean':>10s} " + " ".join(f"{v:>24s}" for v in others))
    for path, controller, dist in cells():
        for metric in METRICS:
            cols, m0 = [], None
            for v in others:
                pairs = [
                    (rows[job_key(base, path, controller, dist, i)], rows[job_key(v, path, controller, dist, i)])
                    for i in seeds
                    if job_key(base, path, controller, dist, i) in rows
                    and job_key(v, path, controller, dist, i) in rows
                ]
                if not pairs:
                    cols.append(f"{'-':>24s}")
                    continue
                a = np.array([p[0]["metrics"][metric] for p in pairs])
                d = np.array([p[1]["metrics"][metric] for p in pairs]) - a
                lo, hi = _ci(d)
                m0 = a.mean()
                star = "*" if (lo > 0 or hi < 0) and abs(d.mean()) >= threshold * abs(m0) else " "
                cols.append(f"{d.mean() / m0:+6.0%} [{lo / m0:+5.0%},{hi / m0:+5.0%}]{star}".rjust(24))
            if m0 is None:
                continue
            cell = f"{path} {controller} {'push' if dist == 'paper' else 'no push'}"
            print(f"{cell:28s} {metric:9s} {m0:10.3f} " + " ".join(cols))
