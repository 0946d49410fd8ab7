"""``mecanum-sim train-anfis``: label data with the automatic rule, train the ANFIS, write its file.

The files go to a folder of the user's, never into the installed package:
``--out-dir`` or, by default, ``anfis_out/`` in the current folder (created
if missing, like every output folder of the CLI). A trained file is used with ``mecanum-sim rollout
--anfis FILE``; the files shipped in ``models/`` are regenerated from a source
checkout with ``--out-dir models``.
"""

from __future__ import annotations

import argparse
import contextlib
import shlex
import time
from pathlib import Path as FilePath

from mecanum_sim.cli.args import add_engine_options, check_engine_options, count, file_name, progress_enabled, seed
from mecanum_sim.cli.report import fmt
from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import probe_folder, protect_files

__all__ = ["DEFAULT_OUT_DIR", "add_parser", "run"]

#: Folder (relative to the current one) the trained files go to without ``--out-dir``.
DEFAULT_OUT_DIR = "anfis_out"
#: Bounds of the labelling and training sizes (the time grows linearly with each).
MAX_RUNS, MAX_CANDIDATES, MAX_LOOKAHEAD, MAX_EPOCHS = 1000, 100, 60, 100_000


def add_parser(sub) -> None:
    """Add the ``train-anfis`` command to the subparsers ``sub``."""
    t = sub.add_parser(
        "train-anfis",
        help="collect labelled data, train the ANFIS, write anfis_out/anfis_<path>.json",
        description="Collect (dl, dphi) -> q training data with the automatic labelling rule (on the kinematic "
        "backend by default), train the 64-rule ANFIS and write it (see mecanum_sim/training/).",
    )
    t.add_argument("--path", default="all", help="'circle', 'infinity' or 'all' (default: all)")
    t.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the run variations, an integer >= 0; same seed, same file (default: 0)",
    )
    t.add_argument(
        "--backend",
        default="kinematic",
        choices=["kinematic", "mujoco"],
        help="plant of the runs and of the labelling lookahead; 'mujoco' labels under slip at many times the CPU "
        "time and writes anfis_<path>_mujoco.json (default: kinematic)",
    )
    _add_size_options(t)
    t.add_argument(
        "--out-dir",
        type=file_name,
        default=None,
        metavar="DIR",
        help=f"folder anfis_<path>.json is written to, created if missing (default: {DEFAULT_OUT_DIR}/ here; "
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


def _add_size_options(t: argparse.ArgumentParser) -> None:
    """``--runs``, ``--candidates``, ``--lookahead``, ``--epochs``: each bounded, with the reason in the message."""
    t.add_argument(
        "--runs",
        type=count("--runs", MAX_RUNS, why="labelled episodes per path; the time grows linearly with it"),
        default=None,
        help=f"labelled episodes per path, at most {MAX_RUNS} (default: 20)",
    )
    t.add_argument(
        "--candidates",
        type=count("--candidates", MAX_CANDIDATES, minimum=2, why="q values run per labelled step"),
        default=None,
        help=f"candidate q per labelled step, log-spaced over the path's q range, 2 to {MAX_CANDIDATES} (default: 12)",
    )
    t.add_argument(
        "--lookahead",
        type=count("--lookahead", MAX_LOOKAHEAD, why="control periods each candidate runs"),
        default=None,
        help=f"control periods each candidate is run for [periods], at most {MAX_LOOKAHEAD} (default: 6)",
    )
    t.add_argument(
        "--epochs",
        type=count("--epochs", MAX_EPOCHS, why="passes over the labelled data"),
        default=None,
        help="training epochs (default: 150, the paper's Table 2)",
    )


def _configs(args: argparse.Namespace):
    from mecanum_sim.training.fit import TrainConfig
    from mecanum_sim.training.labelling import LabelConfig

    label_kwargs = {"seed": args.seed, "backend": args.backend}
    for name, key in (("runs", "runs"), ("candidates", "candidates"), ("lookahead", "lookahead_steps")):
        if getattr(args, name) is not None:
            label_kwargs[key] = getattr(args, name)
    train_kwargs = {} if args.epochs is None else {"epochs": args.epochs}
    return LabelConfig(**label_kwargs), TrainConfig(**train_kwargs)


def _make_folder(out_dir: FilePath, option: str) -> None:
    """Create the output folder if missing and check that files can be written into it."""
    if out_dir.exists() and not out_dir.is_dir():
        hint = "; pass --out-dir DIR" if option != "--out-dir" else ""
        raise ConfigError(f"cannot write to {option} {str(out_dir)!r}: it exists and is not a folder{hint}")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create {option} {str(out_dir)!r}: {exc.strerror or exc}") from None
    probe_folder(out_dir, f"ANFIS files into {str(out_dir)!r}")


def _targets(
    args: argparse.Namespace, paths: list[str], out_dir: FilePath
) -> dict[str, tuple[FilePath, FilePath | None]]:
    """Per path, the ANFIS file and the data CSV (or None) it writes; neither on another output or the store."""
    targets = {}
    for p in paths:
        stem = f"anfis_{p}" if args.backend == "kinematic" else f"anfis_{p}_{args.backend}"
        targets[p] = (out_dir / f"{stem}.json", out_dir / f"{stem}_data.csv" if args.data_csv else None)
    protect_files(
        {"ANFIS file": [a for a, _ in targets.values()], "--data-csv file": [d for _, d in targets.values()]},
        {"--store": args.store},
    )
    return targets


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
    check_engine_options(args)
    if args.resume and not args.store:
        raise ConfigError("--resume continues the labelling in --store FILE; give --store")
    label_cfg, train_cfg = _configs(args)
    mpc = _mpc_config(args.mpc_params)
    out_dir = FilePath(DEFAULT_OUT_DIR if args.out_dir is None else args.out_dir)
    targets = _targets(args, paths, out_dir)
    _make_folder(out_dir, "--out-dir" if args.out_dir is not None else "the default folder")
    progress = progress_enabled(args)
    store = ResultStore(args.store, resume=args.resume) if args.store else contextlib.nullcontext()
    with make_engine(args.engine, workers=args.workers, address=args.ray_address) as engine, store as opened:
        if opened is not None:
            opened.check_task(task_name(label_run), {"X": list, "q": list})
        for p in paths:
            t0 = time.perf_counter()
            target, data_csv = targets[p]
            file, summary = train_and_save(
                p, target, label_cfg, train_cfg, mpc, engine=engine, progress=progress, data_csv=data_csv, store=opened
            )
            print(
                f"{p}: {summary['data_size']} samples, train RMSE {summary['train_rmse']:.4g}, "
                f"check RMSE {fmt(summary['check_rmse'])} (q label std {summary['label_std']:.3g}), "
                f"{time.perf_counter() - t0:.1f} s on {engine.workers} worker(s) -> {file}",
                flush=True,
            )
            print(f"  use it: mecanum-sim rollout --path {p} --anfis {shlex.quote(str(file))}", flush=True)
    return 0
