"""Before/after table for the chassis physics options (models/README.md, "The fast variant").

    python benchmarks/physics_options.py                     # open-loop table, ~2 min
    python benchmarks/physics_options.py --no-open-loop --ensemble 30   # + closed-loop ensembles through the CLI
    python benchmarks/physics_options.py --table-only --store benchmarks/results/physics_options_ensemble.jsonl
                                                             # re-print the ensemble table of models/README.md

Open loop, one row per option set, "default" (the shipped default: 10 rollers,
2 ms, dense Jacobian) first and the ``fast`` variant (8 rollers, 4 ms, sparse;
``variant="fast"``) among the rest:

- speed: simulated seconds per CPU second under pseudo-random wheel commands
  (uniform +-5 rad/s, a new command every 0.5 s); every option set runs one
  0.5 s chunk per round, in a shuffled order, for ``--rounds`` rounds in this
  process, so the ratio to "default" is a paired, interleaved measurement
  (median of the per-round ratios, interquartile range in brackets). CPU time
  is ``time.process_time`` (MuJoCo steps on one thread).
- twist: for the five reference twists of ``benchmarks/chassis_report.py``,
  measured / commanded body twist after a 2 s transient; "worst" is the
  largest |ratio - 1| (the no-slip kinematics is ratio 1), "vs default" the
  largest |ratio - ratio of default|.
- slip: transient slip summed over the five twists, default floor / friction 0.3.
  Also with a longer window (4 s transient, 6 s mean): the 2 s window of the
  tests catches a phase of the roller hand-over cycle, worth up to ~0.008 in a
  ratio (translate+rotate), which the long window averages out.
- ripple: hull ripple of the roller chain (geometry) and the height ripple of P
  while strafing at 0.3 m/s (physics); rest: the contact penetration at rest
  (mean over the active contacts after 2 s), i.e. the static sink.
- random control: every option set on both floors, 3 seeds x 10 s, uniform
  commands over the whole +-7 rad/s range held 0.25 s: MuJoCo warnings, deepest
  contact penetration. Then the same for every shipped scene (``VARIANTS``).

Closed loop (``--ensemble N``): ``mecanum-sim rollout --randomization none``
for seeds i = 1..N with the start pose perturbed by dx, dy ~ N(0, 2 mm),
dphi ~ N(0, 2 mrad) (drawn from ``default_rng([2026, i])``, passed as
``--initial-pose``) around the paper's start, for paths circle and infinity,
controllers anfis-mpc and mpc, with the paper's push and without; the same
perturbation for every variant (paired). Two processes at a time. Every finished rollout is appended to
``--store`` (JSON Lines) as it finishes; a rerun skips what is there (resume)
and the table is computed from the store. The table: per cell, mean and 95 %
bootstrap CI (BCa) per variant, and the paired difference (variant - default)
with its CI, absolute and relative to the default mean; plus CPU seconds per
rollout (the children's user+sys time).

The measured store, ``benchmarks/results/physics_options_ensemble.jsonl``
(the table in models/README.md), is kept byte for byte as it was written on
the branch where the cheaper model was measured (2026-12-16), and its names
are mapped when it is read, not rewritten. There the 8-roller 4 ms model was
called "default" and today's default (bitwise the same physics) "fine", and
its ``command`` fields say ``--variant default`` / ``--variant fine``: that is
what was run, so the file keeps it. Reading maps "default" -> "fast", "fine"
-> "default" and "fine~X" -> "default~X" (the original name stays in
``recorded_variant``). Its code predates the seeded start noise, so its
commands have no ``--randomization none``: run today without it, the seed's
start noise is added to ``--initial-pose``. With it (as this script runs
them) its no-push rows reproduce bit for bit (checked for seed 1 on both
variants); its push rows do not, the push having been reworked since (the
guided force pulse). So new runs neither resume nor extend that store:
``--ensemble`` and ``--sensitivity`` refuse a store holding such rows and
write to ``--store`` (default ``benchmarks/results/fast_variant_ensemble.jsonl``).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from chassis_report import REFERENCE_TWISTS, drive_twist, interleaved_speed, random_drive
from physics_ensemble import DEFAULT_STORE, ROOT, SENSITIVITY, read_store, run_ensemble, run_sensitivity
from physics_tables import print_ensemble, print_summary

from mecanum_sim.physics.model import VARIANTS, kinematics_from_model, load_model, model_dir

# --------------------------------------------------------------------------- option sets


@dataclass(frozen=True)
class OptionSet:
    """A shipped variant with physics options overridden through MjSpec."""

    label: str
    variant: str
    timestep: float | None = None
    jacobian: str | None = None  # "dense" | "sparse" | "auto"
    contact_timeconst: float | None = None  # solref[0] of every colliding geom
    solver: str | None = None  # "newton" | "cg" | "pgs"
    cone: str | None = None  # "pyramidal" | "elliptic"
    iterations: int | None = None
    tolerance: float | None = None

    def compile(self, floor_friction: float | None = None) -> mujoco.MjModel:
        spec = mujoco.MjSpec.from_file(str(model_dir() / VARIANTS.get(self.variant)))
        if self.timestep is not None:
            spec.option.timestep = self.timestep
        if self.jacobian is not None:
            spec.option.jacobian = getattr(mujoco.mjtJacobian, f"mjJAC_{self.jacobian.upper()}")
        if self.solver is not None:
            spec.option.solver = getattr(mujoco.mjtSolver, f"mjSOL_{self.solver.upper()}")
        if self.cone is not None:
            spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{self.cone.upper()}")
        if self.iterations is not None:
            spec.option.iterations = self.iterations
        if self.tolerance is not None:
            spec.option.tolerance = self.tolerance
        for geom in spec.geoms:
            if geom.contype or geom.conaffinity:
                if self.contact_timeconst is not None:
                    geom.solref = [self.contact_timeconst, geom.solref[1]]
                if floor_friction is not None and geom.name == "floor":
                    geom.friction = [floor_friction, geom.friction[1], geom.friction[2]]
        return spec.compile()


OPTION_SETS = [
    OptionSet("default: 10 rollers, 2 ms, dense", "default"),
    OptionSet("default + sparse Jacobian", "default", jacobian="sparse"),
    # MuJoCo raises a contact time constant below 2 timesteps to 2 timesteps
    # (bitwise the same as writing 0.008): stated explicitly here.
    OptionSet("default + 4 ms (contact 8 ms)", "default", timestep=0.004, contact_timeconst=0.008),
    OptionSet("8 rollers, 2 ms, dense", "fast", timestep=0.002, jacobian="dense", contact_timeconst=0.005),
    OptionSet("fast: 8 rollers, 4 ms, sparse", "fast"),
    OptionSet("rejected: 8 rollers, 5 ms (contact 10 ms)", "fast", timestep=0.005, contact_timeconst=0.010),
    OptionSet("rejected: default + CG solver", "default", solver="cg"),
    OptionSet("rejected: default + PGS solver", "default", solver="pgs"),
    OptionSet("rejected: default + elliptic cones", "default", cone="elliptic"),
    OptionSet("rejected: default + 10 iterations, tol 1e-6", "default", iterations=10, tolerance=1e-6),
]


# --------------------------------------------------------------------------- accuracy


def open_loop(option: OptionSet, random_seconds: float, seeds: int) -> dict:
    model = option.compile()
    low = option.compile(floor_friction=0.3)
    kin, geo = kinematics_from_model(model)
    kin_low = kinematics_from_model(low)[0]
    ratios, long_ratios, slip, slip_low, warnings = {}, {}, 0.0, 0.0, 0
    for name, twist in REFERENCE_TWISTS.items():
        r = drive_twist(model, kin, twist)
        r_low = drive_twist(low, kin_low, twist)
        ratios[name] = r.ratio
        long = drive_twist(model, kin, twist, settle_s=4.0, measure_s=6.0)
        long_ratios[name] = long.ratio
        warnings += long.warnings
        slip += float(np.sum(r.transient_slip))
        slip_low += float(np.sum(r_low.transient_slip))
        warnings += r.warnings + r_low.warnings
    strafe = drive_twist(model, kin, [0.0, 0.3, 0.0])
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=int(round(2.0 / model.opt.timestep)))
    rest_penetration = float(-np.mean(data.contact.dist[: data.ncon]))
    rnd = [random_drive(m, seed=s, seconds=random_seconds) for m in (model, low) for s in range(seeds)]
    return dict(
        ratios=ratios,
        long_ratios=long_ratios,
        slip=slip,
        slip_low=slip_low,
        hull_ripple=float(geo.hull_ripple.max()),
        strafe_ripple=strafe.height_ripple,
        rest_penetration=rest_penetration,
        rolling_radius=float(geo.rolling_radius.mean()),
        twist_warnings=warnings,
        random_warnings=sum(sum(r.warnings.values()) for r in rnd) + sum(not r.finite for r in rnd),
        penetration=max(r.max_penetration for r in rnd),
        min_up=min(r.min_up for r in rnd),
    )


def print_open_loop(rounds: int, random_seconds: float, seeds: int) -> None:
    models = {o.label: o.compile() for o in OPTION_SETS}
    print(f"speed: {rounds} interleaved rounds of 0.5 s per option set, CPU time, ratio = median over rounds [IQR]")
    speed = interleaved_speed(models, rounds=rounds)
    rows = {o.label: open_loop(o, random_seconds, seeds) for o in OPTION_SETS}
    ref = rows[OPTION_SETS[0].label]
    header = (
        f"{'option set':44s} {'sim-s/CPU-s':>11s} {'speed vs default':>20s} {'|twist-1|':>9s} {'long':>6s} "
        f"{'vs def':>7s} {'long':>6s} {'slip':>6s} {'mu 0.3':>6s} {'hull':>7s} {'strafe z':>8s} {'rest':>7s} "
        f"{'random':>7s} {'warnings':>8s}"
    )
    print(header)
    for o in OPTION_SETS:
        r, s = rows[o.label], speed[o.label]
        worst = {w: max(np.nanmax(np.abs(v - 1.0)) for v in r[w].values()) for w in ("ratios", "long_ratios")}
        vs_ref = {w: max(np.nanmax(np.abs(v - ref[w][k])) for k, v in r[w].items()) for w in ("ratios", "long_ratios")}
        warn = r["twist_warnings"] + r["random_warnings"] + s.warnings
        print(
            f"{o.label:44s} {s.sim_per_cpu:11.1f} {s.ratio:7.2f}x [{s.q25:.2f}-{s.q75:.2f}] "
            f"{worst['ratios']:9.3f} {worst['long_ratios']:6.3f} {vs_ref['ratios']:7.3f} {vs_ref['long_ratios']:6.3f} "
            f"{r['slip']:6.3f} {r['slip_low']:6.3f} {r['hull_ripple'] * 1e3:4.2f} mm "
            f"{r['strafe_ripple'] * 1e3:5.2f} mm {r['rest_penetration'] * 1e3:4.2f} mm {r['penetration'] * 1e3:4.2f} "
            f"mm {warn:8d}"
        )
    print("  |twist-1|: worst |measured/commanded - 1| over the five twists (2 s window as in the tests; 'long': 6 s);")
    print(
        "  vs def: worst |ratio - ratio of default|; slip: transient slip summed over the twists, friction 1.0 / 0.3;"
    )
    print("  hull: roller-chain ripple; strafe z: height ripple of P at 0.3 m/s; rest: contact penetration at rest;")
    print("  random: deepest penetration under random commands; warnings: MuJoCo warnings in all of the above.")
    for window, title in (("ratios", "2 s window"), ("long_ratios", "long window")):
        print(f"\ntwist ratios, {title} (measured / commanded, non-zero components):")
        print(f"{'option set':44s} " + " ".join(f"{k:>20s}" for k in REFERENCE_TWISTS))
        for o in OPTION_SETS:
            cells = []
            for k in REFERENCE_TWISTS:
                v = rows[o.label][window][k]
                cells.append(" ".join(f"{x:.3f}" for x in v[~np.isnan(v)]))
            print(f"{o.label:44s} " + " ".join(f"{c:>20s}" for c in cells))
    print(f"\nrandom control over every shipped scene ({seeds} seeds x {random_seconds:g} s, +-7 rad/s held 0.25 s):")
    for variant in VARIANTS:
        scene = VARIANTS.get(variant)
        reps = [random_drive(load_model(variant), seed=s, seconds=random_seconds) for s in range(seeds)]
        warn = {}
        for r in reps:
            for k, v in r.warnings.items():
                warn[k] = warn.get(k, 0) + v
        print(
            f"  {variant:14s} {scene:24s} warnings {warn or 0}, finite {all(r.finite for r in reps)}, "
            f"min up {min(r.min_up for r in reps):.5f}, deepest penetration "
            f"{max(r.max_penetration for r in reps) * 1e3:.2f} mm"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=200, help="interleaved speed rounds (default 200)")
    parser.add_argument(
        "--random-seconds", type=float, default=10.0, help="seconds per random-control run (default 10)"
    )
    parser.add_argument("--seeds", type=int, default=3, help="random-control seeds per scene (default 3)")
    parser.add_argument(
        "--ensemble", type=int, default=0, metavar="N", help="closed-loop seeds per cell (default 0: none)"
    )
    parser.add_argument(
        "--variants",
        default="default,fast",
        help="variants compared, the first is the baseline (default: default,fast)",
    )
    parser.add_argument(
        "--store",
        type=Path,
        default=DEFAULT_STORE,
        help=f"ensemble results (default {DEFAULT_STORE.relative_to(ROOT)})",
    )
    parser.add_argument("--workers", type=int, default=2, help="rollout processes at a time (default 2)")
    parser.add_argument("--threshold", type=float, default=0.10, help="relative difference that matters (default 0.10)")
    parser.add_argument(
        "--sensitivity",
        type=int,
        default=0,
        metavar="N",
        help="also run N seeds per no-push cell of the default model's sensitivity references (default 0)",
    )
    parser.add_argument("--table-only", action="store_true", help="only print the ensemble table from the store")
    parser.add_argument(
        "--no-open-loop", action="store_true", help="skip the open-loop table (run or print ensembles only)"
    )
    args = parser.parse_args()
    variants = args.variants.split(",")
    print(
        f"mujoco {mujoco.__version__}, numpy {np.__version__}, python {platform.python_version()}, "
        f"{platform.machine()}, {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d')}"
    )
    if not args.table_only:
        if not args.no_open_loop:
            print_open_loop(args.rounds, args.random_seconds, args.seeds)
        if args.ensemble:
            run_ensemble(args.ensemble, variants, args.store, args.workers)
        if args.sensitivity:
            run_sensitivity(args.sensitivity, args.store, args.workers)
    if args.ensemble or args.sensitivity or args.table_only:
        present = {r["variant"] for r in read_store(args.store).values()}
        compared = variants + [v for v in SENSITIVITY if v in present and v not in variants]
        print_ensemble(args.store, compared, args.threshold)
        print_summary(args.store, compared, args.threshold)


if __name__ == "__main__":
    main()
