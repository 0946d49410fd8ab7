"""``mecanum-sim train-anfis``: label data with the automatic rule, train the ANFIS, write its file.

The files go to a folder of the user's, never into the installed package:
``--out-dir`` (which must exist) or, by default, ``anfis_out/`` in the
current folder (created). A trained file is used with ``mecanum-sim rollout
--anfis FILE``; the files shipped in ``models/`` are regenerated from a source
checkout with ``--out-dir models``.
"""

from __future__ import annotations

import argparse
import contextlib
import shlex
import time
from pathlib import Path as FilePath

from mecanum_sim.cli.args import add_engine_options, file_name, progress_enabled, seed
from mecanum_sim.cli.report import fmt
from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import probe_folder

__all__ = ["DEFAULT_OUT_DIR", "add_parser", "run"]

#: Folder (relative to the current one) the trained files go to without ``--out-dir``.
DEFAULT_OUT_DIR = "anfis_out"


def add_parser(sub) -> None:
    """Add the ``train-anfis`` command to the subparsers ``sub``."""
    t = sub.add_parser(
        "train-anfis",
        help="collect labelled data, train the ANFIS, write anfis_out/anfis_<path>.json",
        description="Collect (dl, dphi) -> q training data with the automatic labelling rule (on the kinematic backend by default), train the 64-rule ANFIS and write it (see mecanum_sim/labelling.py and mecanum_sim/training.py).",
    )
    t.add_argument("--path", default="all", help="'circle', 'infinity' or 'all' (default: all)")
    t.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the run variations, an integer >= 0; same seed, same file (default: 0)",
    )
    t.add_argument("--runs", type=int, default=None, help="labelled episodes per path (default: 20)")
    t.add_argument(
        "--backend",
        default="kinematic",
        choices=["kinematic", "mujoco"],
        help="plant of the runs and of the labelling lookahead; 'mujoco' labels under slip at ~45x the CPU time (~14 min on 2 free cores) and writes anfis_<path>_mujoco.json (default: kinematic)",
    )
    t.add_argument(
        "--candidates",
        type=int,
        default=None,
        help="candidate q per labelled step, log-spaced over the path's q range (default: 12)",
    )
    t.add_argument(
        "--lookahead", type=int, default=None, help="control periods each candidate is run for [periods] (default: 6)"
    )
    t.add_argument("--epochs", type=int, default=None, help="training epochs (default: 150, the paper's Table 2)")
    t.add_argument(
        "--out-dir",
        type=file_name,
        default=None,
        metavar="DIR",
        help=f"existing folder anfis_<path>.json is written to (default: {DEFAULT_OUT_DIR}/ in the current folder, created; "
        "never the installed package: regenerate the shipped files from a source checkout with --out-dir models)",
    )
    t.add_argument(
        "--data-csv", action="store_true", help="also write the labelled data as anfis_<path>_data.csv next to it"
    )
    add_engine_options(t, "labelled runs")
    t.add_argument(
        "--store",
        type=file_name,
        default=None,
        metavar="FILE.jsonl",
        help="append every finished labelled run to this JSON Lines result store",
    )
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue the labelling in --store: stored runs are not run again (same settings, same data)",
    )
    t.add_argument(
        "--mpc-params",
        metavar="FILE.json",
        default=None,
        help="label with the MPC of this parameter file (e.g. `mecanum-sim tune mpc`'s: its rho, N_p, ...; "
        "its q is what the labels choose, so it is not used)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(run=run)


def _mpc_config(file: str | None):
    """The labelling MPC: the defaults, or a parameter file's MPC settings (its q left out)."""
    from controllers.mpc import MPCConfig
    from mecanum_sim.runs.params import read_params

    if file is None:
        return MPCConfig()
    params = read_params(file, "mpc").params
    return MPCConfig(**{k: v for k, v in params.items() if k != "weight_ratio_q"})


def _configs(args: argparse.Namespace):
    from mecanum_sim.training.fit import TrainConfig
    from mecanum_sim.training.labelling import LabelConfig

    label_kwargs = {"seed": args.seed, "backend": args.backend}
    for name, key in (("runs", "runs"), ("candidates", "candidates"), ("lookahead", "lookahead_steps")):
        if getattr(args, name) is not None:
            label_kwargs[key] = getattr(args, name)
    train_kwargs = {}
    if args.epochs is not None:
        if args.epochs < 1:
            raise ConfigError(f"--epochs must be >= 1, got {args.epochs}")
        train_kwargs["epochs"] = args.epochs
    return LabelConfig(**label_kwargs), TrainConfig(**train_kwargs)


def _out_dir(args: argparse.Namespace) -> FilePath:
    """The checked output folder: ``--out-dir`` as given (it must exist), or :data:`DEFAULT_OUT_DIR`, created."""
    if args.out_dir is None:
        out_dir = FilePath(DEFAULT_OUT_DIR)
        if out_dir.exists() and not out_dir.is_dir():
            raise ConfigError(f"cannot write to {DEFAULT_OUT_DIR!r}: it exists and is not a folder; pass --out-dir DIR")
    else:
        out_dir = FilePath(args.out_dir)
        if not out_dir.is_dir():
            state = "is not a folder" if out_dir.exists() else "does not exist"
            raise ConfigError(f"cannot write to --out-dir {str(out_dir)!r}: the folder {state}")
    return out_dir


def run(args: argparse.Namespace) -> int:
    """Run the ``train-anfis`` command; returns the exit code."""
    from mecanum_sim.runs.engine import make_engine
    from mecanum_sim.runs.store import ResultStore, task_name
    from mecanum_sim.training.fit import train_and_save
    from mecanum_sim.training.labelling import label_run

    paths = ["circle", "infinity"] if args.path == "all" else [args.path]
    for p in paths:
        if p not in ("circle", "infinity"):
            raise ConfigError(f"--path must be circle, infinity or all; got {args.path!r}")
    label_cfg, train_cfg = _configs(args)
    mpc = _mpc_config(args.mpc_params)
    out_dir = _out_dir(args)
    out_dir.mkdir(exist_ok=True)
    probe_folder(out_dir, f"ANFIS files into {str(out_dir)!r}")
    if args.resume and not args.store:
        raise ConfigError("--resume continues the labelling in --store FILE; give --store")
    progress = progress_enabled(args)
    store = ResultStore(args.store, resume=args.resume) if args.store else contextlib.nullcontext()
    with make_engine(args.engine, workers=args.workers, address=args.ray_address) as engine, store as opened:
        if opened is not None:
            opened.check_task(task_name(label_run))
        for p in paths:
            t0 = time.perf_counter()
            stem = f"anfis_{p}" if args.backend == "kinematic" else f"anfis_{p}_{args.backend}"
            target = out_dir / f"{stem}.json"
            data_csv = out_dir / f"{stem}_data.csv" if args.data_csv else None
            file, summary = train_and_save(
                p, target, label_cfg, train_cfg, mpc, engine=engine, progress=progress, data_csv=data_csv, store=opened
            )
            print(
                f"{p}: {summary['data_size']} samples, train RMSE {summary['train_rmse']:.4g}, check RMSE {fmt(summary['check_rmse'])} "
                f"(q label std {summary['label_std']:.3g}), {time.perf_counter() - t0:.1f} s on {engine.workers} worker(s) -> {file}",
                flush=True,
            )
            print(f"  use it: mecanum-sim rollout --path {p} --anfis {shlex.quote(str(file))}", flush=True)
    return 0
