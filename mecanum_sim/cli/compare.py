"""``mecanum-sim compare``: the paper's Tables 4-11 as paired-seed ensembles (:mod:`mecanum_sim.runs.ensemble`)."""

from __future__ import annotations

import argparse
import contextlib
import math
import time
from dataclasses import replace
from pathlib import Path as FilePath

from mecanum_sim.cli.args import (
    add_engine_options,
    add_scenario_options,
    check_engine_options,
    count,
    file_name,
    mpc_overrides,
    progress_enabled,
)
from mecanum_sim.cli.limits import check_scenario_size
from mecanum_sim.cli.report import write_json, write_text
from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import check_output_file, probe_folder, protect_files

__all__ = ["DEFAULT_SEEDS", "add_parser", "json_document", "markdown_table", "run"]


_HEADER = [
    "| backend | path | push | arm | N | dl peak | dphi peak | dl max-min | dphi max-min |",
    "|---|---|---|---|---|---|---|---|---|",
]
#: Default seeds per arm and cell (the published tables' N; docs/ gives the CI widths it reaches).
DEFAULT_SEEDS = 12


def _add_seed_options(c) -> None:
    """``--seeds N`` and ``--seed-start S``: the paired seeds S..S+N-1."""
    c.add_argument(
        "--seeds",
        type=_seed_count,
        default=DEFAULT_SEEDS,
        metavar="N",
        help=f"seeds per arm and cell, paired across arms, 4 to 1000 (default: {DEFAULT_SEEDS})",
    )
    c.add_argument(
        "--seed-start",
        type=count("--seed-start", 10**9, minimum=0),
        default=0,
        metavar="S",
        help="first seed: the seeds are S..S+N-1, so a table can be checked on fresh seeds (default: 0)",
    )


def add_parser(sub) -> None:
    """Add the ``compare`` command to the subparsers ``sub``."""
    c = sub.add_parser(
        "compare",
        help="the paper's Tables 4-11 as ensembles: ANFIS-MPC vs fixed MPC over N paired seeds, with CIs and tests",
        description=(
            "Every cell (backend x paper path x push) runs ANFIS-MPC, the fixed MPC at the paper's q, a fixed-q sweep "
            "(5-200) and a retuned sweep (rho = 1000) on the same N seeds (paired). Prints mean, sd and 95 % BCa "
            "bootstrap CI of each metric over a common window t >= 15 s, and ANFIS-MPC against the paper's q, the best "
            "fixed q and the best retuned MPC (each chosen on one half of the seeds, reported on the other): paired "
            "P_or "
            "with its CI, win rate and Wilcoxon / sign test (* = p < 0.05)."
        ),
    )
    add_scenario_options(c, single=False)
    c.add_argument(
        "--backend",
        default="mujoco,kinematic",
        help="comma-separated backends: mujoco, kinematic (default: mujoco,kinematic)",
    )
    c.add_argument("--paths", default="circle,infinity", help="comma-separated paper paths (default: circle,infinity)")
    _add_seed_options(c)
    c.add_argument(
        "--anfis-tag",
        default=None,
        metavar="TAG",
        help="ANFIS-MPC uses anfis_<path>_<TAG>.json, e.g. 'mujoco' for the files of `train-anfis --backend mujoco` "
        "(default: anfis_<path>.json)",
    )
    c.add_argument(
        "--anfis-dir",
        type=file_name,
        default=None,
        metavar="DIR",
        help="folder of the ANFIS files, e.g. anfis_out for the files `mecanum-sim train-anfis` writes (default: the "
        "shipped models/ folder)",
    )
    c.add_argument(
        "--params",
        action="append",
        type=file_name,
        default=None,
        metavar="FILE",
        help="also run the controller of this parameter file (from `mecanum-sim tune`) as an extra arm "
        "'<controller>@<file stem>' in every cell, on every seed, compared with ANFIS-MPC; "
        "the other arms stay (repeatable)",
    )
    add_engine_options(c, "rollouts")
    _add_output_options(c)
    c.set_defaults(run=run)


def _add_output_options(c: argparse.ArgumentParser) -> None:
    """``--store``, ``--resume``, ``--figures``, ``--json``, ``--markdown``."""
    c.add_argument(
        "--store",
        type=file_name,
        default=None,
        metavar="FILE.jsonl",
        help="append every finished rollout to this JSON Lines result store (spec hash, seed, versions, metrics)",
    )
    c.add_argument(
        "--resume", action="store_true", help="continue the sweep in --store: stored rollouts are not run again"
    )
    c.add_argument(
        "--figures",
        type=file_name,
        default=None,
        metavar="DIR",
        help="also write the paper-style figures (trajectory, dl(t), dphi(t); its Figs. 9-20) of seed 0 as PNG files "
        "into DIR (needs matplotlib: pip install 'mecanum-sim[plot]')",
    )
    c.add_argument("--json", type=file_name, default=None, metavar="FILE", help="write all metrics as JSON to FILE")
    c.add_argument(
        "--markdown", type=file_name, default=None, metavar="FILE", help="write the table as Markdown to FILE"
    )


def _names(text: str) -> list[str]:
    return [name.strip() for name in text.split(",") if name.strip()]


def _prepare_figures(folder: str) -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ConfigError("--figures needs matplotlib: pip install 'mecanum-sim[plot]'") from None
    try:
        FilePath(folder).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create figure folder {folder!r}: {exc.strerror or exc}") from None
    probe_folder(folder, f"figures into {folder!r}")


def _seed_count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 4 <= n <= 1000:  # the split-half selection needs >= 2 seeds per half
        raise argparse.ArgumentTypeError(f"--seeds must be an integer in [4, 1000], got {text!r}")
    return n


def _seed_list(args: argparse.Namespace) -> list[int]:
    return list(range(args.seed_start, args.seed_start + args.seeds))


def _jobs(args: argparse.Namespace):
    """The ensemble's jobs, every cell's scenario checked and no output on an input, before anything runs."""
    from mecanum_sim.runs.compare import validate
    from mecanum_sim.runs.ensemble import Cell, ensemble_jobs
    from mecanum_sim.runs.experiments import make_env
    from mecanum_sim.runs.factories import default_anfis_file
    from mecanum_sim.runs.params import tuned_arms

    backends, paths = _names(args.backend), _names(args.paths)
    validate(backends, paths, 0, 1, args.duration)
    anfis = _anfis_files(paths, args.anfis_tag, args.anfis_dir)
    protect_files(
        {"--json": args.json, "--markdown": args.markdown, "--store": args.store},
        {
            "--anfis-dir": args.anfis_dir,
            "ANFIS file": list(anfis.values()) or [default_anfis_file(p) for p in paths],
            "--params": list(args.params or ()),
        },
    )
    cells = [Cell(b, p, pushed) for b in backends for p in paths for pushed in (False, True)]
    tuned, notes = tuned_arms(args.params or (), _seed_list(args))
    for note in notes:
        print(note)
    jobs = ensemble_jobs(cells, _seed_list(args), args.duration, anfis, tuned)
    extra = dict(variant=args.variant, floor_friction=args.floor_friction, control_period=args.control_period)
    overrides = mpc_overrides(args)
    jobs = [(c, a, s, replace(spec, **extra, mpc={**overrides, **spec.mpc})) for c, a, s, spec in jobs]
    seen = set()
    for cell, _, _, spec in jobs:  # every cell's scenario is checked before anything runs
        if cell not in seen:
            seen.add(cell)
            make_env(spec)
    return jobs


def _anfis_files(paths: list[str], tag: str | None, folder: str | None) -> dict[str, str]:
    """The ANFIS file of each path: ``<folder>/anfis_<path>[_<tag>].json`` (default folder: the shipped models/)."""
    from mecanum_sim.physics.model import anfis_file

    if tag is None and folder is None:
        return {}
    if folder is not None and not FilePath(folder).is_dir():
        raise ConfigError(
            f"--anfis-dir {folder!r} is not a folder; give the folder `mecanum-sim train-anfis --out-dir DIR` wrote "
            "(default anfis_out)"
        )
    files = {p: str(anfis_file(p if tag is None else f"{p}_{tag}", folder)) for p in paths}
    for file in files.values():
        if not FilePath(file).is_file():
            raise ConfigError(
                f"ANFIS file {file!r} does not exist. `mecanum-sim train-anfis --out-dir DIR` writes anfis_<path>.json "
                "(with --backend mujoco: anfis_<path>_mujoco.json) into DIR (default anfis_out); "
                "compare them with --anfis-dir DIR (and --anfis-tag mujoco)"
            )
    return files


def run(args: argparse.Namespace) -> int:
    """Run the ``compare`` command; returns the exit code."""
    from mecanum_sim.runs.engine import make_engine
    from mecanum_sim.runs.ensemble import ENSEMBLE_METRICS, analyse, window_metrics
    from mecanum_sim.runs.store import ResultStore, task_name

    check_scenario_size(args, None)
    check_engine_options(args)
    if args.resume and not args.store:
        raise ConfigError("--resume continues the sweep in --store FILE; give --store")
    jobs = _jobs(args)
    for file in (args.json, args.markdown):
        if file:
            check_output_file(file, "output")
    if args.figures:
        _prepare_figures(args.figures)
    start = time.perf_counter()
    store = ResultStore(args.store, resume=args.resume) if args.store else contextlib.nullcontext()
    with make_engine(args.engine, workers=args.workers, address=args.ray_address) as engine, store as opened:
        if opened is not None:
            number = (int, float)
            opened.check_task(
                task_name(window_metrics), {**dict.fromkeys(ENSEMBLE_METRICS, number), "termination_reason": str}
            )
        held = len(opened) if opened is not None else 0
        metrics = engine.map(
            window_metrics, [spec for *_, spec in jobs], progress=progress_enabled(args), desc="rollouts", store=opened
        )
        workers = engine.workers
        ran = len(opened) - held if opened is not None else len(jobs)
    report = analyse(jobs, metrics, _seed_list(args))
    wall = time.perf_counter() - start
    table = markdown_table(report)
    print(
        f"dl in cm, dphi in 0.01 rad (the paper's Eq. 29 units) over t >= {report.window_start_s:g} s; mean [95 % BCa "
        "CI] over N paired seeds"
    )
    print(
        "P_or = (baseline - anfis) / baseline of the means (Eq. 32) with a paired bootstrap CI; win = share of seeds "
        "ANFIS-MPC is better; * = paired test p < 0.05"
    )
    print(table)
    reused = f", {len(jobs) - ran} taken from the store" if ran < len(jobs) else ""
    print(
        f"{len(jobs)} rollouts ({ran} run{reused}) in {wall:.1f} s wall on {workers} worker(s) ({args.engine} engine)"
    )
    if args.markdown:
        write_text(args.markdown, table + "\n", "Markdown table")
    if args.json:
        write_json(args.json, json_document(report, wall, workers, args.engine))
    if args.figures:
        _write_figures(args)
    return 0


def _write_figures(args: argparse.Namespace) -> None:
    from mecanum_sim.io.figures import write_comparison_figures
    from mecanum_sim.runs.compare import compare

    single = compare(
        _names(args.backend),
        _names(args.paths),
        sweep=0,
        workers=2,
        duration=args.duration,
        variant=args.variant,
        floor_friction=args.floor_friction,
        control_period=args.control_period,
        mpc=mpc_overrides(args),
    )
    files = write_comparison_figures(single, FilePath(args.figures))
    print(f"figures (seed 0): {len(files)} PNG files in {args.figures}")


def _summary(s) -> str:
    return f"{s.mean:.3g} [{s.ci.low:.3g}, {s.ci.high:.3g}]" if math.isfinite(s.mean) else "-"


def _versus(c) -> str:
    if not math.isfinite(c.p_or):
        return "-"
    mark = "*" if c.significant else ""
    return f"{c.p_or:+.0%} [{c.p_or_ci.low:+.0%}, {c.p_or_ci.high:+.0%}] win {c.win_rate:.0%}{mark}"


_METRIC_COLUMNS = ("dl_peak", "dphi_peak", "dl_peak_to_peak", "dphi_peak_to_peak")


def markdown_table(report) -> str:
    """The ensemble report as the Markdown table: each arm's means with CIs, then ANFIS-MPC's paired verdicts."""
    lines = list(_HEADER)
    for cell in report.cells:
        c = cell.cell
        push = "yes" if c.pushed else "no"
        names = {
            "anfis-mpc": "anfis-mpc",
            "mpc": "mpc (paper q)",
            cell.best_q: f"best fixed {cell.best_q}",
            cell.best_retuned: f"best retuned {cell.best_retuned}",
        }
        for label, summaries in cell.summaries.items():
            cols = " | ".join(_summary(summaries[m]) for m in _METRIC_COLUMNS)
            lines.append(
                f"| {c.backend} | {c.path} | {push} | {names.get(label, label)} | {summaries['dl_peak'].n} | {cols} |"
            )
        for baseline, verdicts in cell.versus.items():
            cols = " | ".join(_versus(verdicts[m]) for m in _METRIC_COLUMNS)
            lines.append(
                f"| {c.backend} | {c.path} | {push} | anfis-mpc vs {baseline} | {verdicts['dl_peak'].n} | {cols} |"
            )
    return "\n".join(lines)


def _plain(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, tuple) and hasattr(value, "_asdict"):
        return {k: _plain(v) for k, v in value._asdict().items()}
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def json_document(report, wall_time_s: float, workers: int, engine: str) -> dict:
    """The ensemble report as the JSON document of ``--json`` (NaN as null), with the versions it ran under."""
    from mecanum_sim.runs.versions import versions

    cells = []
    for cell in report.cells:
        c = cell.cell
        cells.append(
            {
                "backend": c.backend,
                "path": c.path,
                "push": c.pushed,
                "n": cell.n,
                "best_fixed_q": cell.best_q,
                "best_retuned": cell.best_retuned,
                "summaries": _plain(cell.summaries),
                "anfis_versus": _plain(cell.versus),
                "failures": cell.failures,
            }
        )
    return {
        "seeds": list(report.seeds),
        "window_start_s": report.window_start_s,
        "wall_time_s": wall_time_s,
        "workers": workers,
        "engine": engine,
        "versions": versions(),
        "cells": cells,
    }
