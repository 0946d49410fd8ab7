"""``mecanum-sim compare``: the paper's Tables 4-11, formatted from :func:`mecanum_sim.compare.compare`."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path as FilePath

from mecanum_sim.cli.args import add_scenario_options, file_name, mpc_overrides, progress_enabled, refuse_same_files
from mecanum_sim.cli.limits import check_scenario_size
from mecanum_sim.cli.report import finite_or_none, write_json, write_text
from mecanum_sim.errors import ConfigError
from mecanum_sim.files import check_output_file, probe_folder

__all__ = ["add_parser", "json_document", "markdown_table", "run"]

_HEADER = [
    "| backend | path | push | controller | dl peak | dphi peak | dl max-min | dphi max-min | settle [s] | solver fails |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


def add_parser(sub) -> None:
    """Add the ``compare`` command to the subparsers ``sub``."""
    c = sub.add_parser("compare", help="the paper's Tables 4-11: fixed MPC vs ANFIS-MPC, both paths, with and without push", description="Reproduce the paper's Tables 4-11 (fixed-weight MPC vs ANFIS-MPC on both paths, with and without the push) on the chosen backends, with the paper's values and P_or per cell, plus the best fixed q of a sweep.")
    add_scenario_options(c, single=False)
    c.add_argument("--backend", default="mujoco,kinematic", help="comma-separated backends: mujoco, kinematic (default: mujoco,kinematic)")
    c.add_argument("--paths", default="circle,infinity", help="comma-separated paper paths (default: circle,infinity)")
    c.add_argument("--sweep", type=int, default=8, metavar="N", help="fixed-q values per path swept over the path's q range to find the best fixed q, 0 for none (default: 8)")
    c.add_argument("--anfis-tag", default=None, metavar="TAG", help="ANFIS-MPC uses models/anfis_<path>_<TAG>.json, e.g. 'mujoco' for the files of `train-anfis --backend mujoco` (default: models/anfis_<path>.json)")
    c.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="worker processes for the rollouts (default: 2, or 1 on a 1-core machine)")
    c.add_argument("--figures", type=file_name, default=None, metavar="DIR", help="write the paper-style figures (trajectory, dl(t), dphi(t); its Figs. 9-20) as PNG files into DIR (needs matplotlib: pip install 'mecanum-sim[plot]')")
    c.add_argument("--json", type=file_name, default=None, metavar="FILE", help="write all metrics as JSON to FILE")
    c.add_argument("--markdown", type=file_name, default=None, metavar="FILE", help="write the table as Markdown to FILE")
    c.set_defaults(run=run)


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


def _progress(done: int, total: int, spec, result, wall: float) -> None:
    push = "push" if spec.disturbance else "no push"
    print(f"[{done}/{total}] {spec.backend} {spec.path} {push} {spec.label()}: dl peak {result.metrics.dl_peak:.3g} cm, dphi peak {result.metrics.dphi_peak:.3g} ({wall:.1f} s)", flush=True)


def run(args: argparse.Namespace) -> int:
    """Run the ``compare`` command; returns the exit code."""
    from mecanum_sim.compare import compare, validate

    backends, paths = _names(args.backend), _names(args.paths)
    validate(backends, paths, args.sweep, args.workers, args.duration)
    check_scenario_size(args, None)
    refuse_same_files({"--json": args.json, "--markdown": args.markdown})
    for file in (args.json, args.markdown):
        if file:
            check_output_file(file, "output")
    if args.figures:
        _prepare_figures(args.figures)
    overrides = dict(variant=args.variant, floor_friction=args.floor_friction, duration=args.duration, control_period=args.control_period, mpc=mpc_overrides(args))
    result = compare(
        backends,
        paths,
        sweep=args.sweep,
        anfis_tag=args.anfis_tag,
        workers=args.workers,
        on_result=_progress if progress_enabled(args) else None,
        **overrides,
    )
    table = markdown_table(result)
    print("dl in cm, dphi in 0.01 rad (the paper's Eq. 29 units), measured from the scenario's common settling time")
    print("(the later of fixed MPC and ANFIS-MPC, column 'settle'); P_or = (fixed - anfis) / fixed (Eq. 32); 'best fixed q' = lowest dl peak of the sweep")
    print(table)
    print(f"{result.rollouts} rollouts in {result.wall_time_s:.1f} s wall on {result.workers} worker(s)")
    if args.markdown:
        write_text(args.markdown, table + "\n", "Markdown table")
    if args.json:
        write_json(args.json, json_document(result))
    if args.figures:
        from mecanum_sim.figures import write_comparison_figures

        files = write_comparison_figures(result, FilePath(args.figures))
        print(f"figures: {len(files)} PNG files in {args.figures}")
    return 0


def _cell(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}"


def _ratios(ratios: dict[str, float]) -> str:
    return " | ".join(f"{r:+.0%}" if math.isfinite(r) else "-" for r in ratios.values())


def markdown_table(comparison) -> str:
    """The comparison as the Markdown table the CLI prints: our rows, P_or, the paper's rows per scenario."""
    from mecanum_sim.compare import TABLE_METRICS

    lines = list(_HEADER)
    for case in comparison.scenarios:
        backend, path, disturbed = case.scenario
        push = "yes" if disturbed else "no"
        rows = [(f"mpc q={case.fixed_q:g}", case.fixed), ("anfis-mpc", case.anfis)]
        if case.best is not None:
            rows.append((f"best fixed q={case.best.q:.3g}", case.best.metrics))
        for name, m in rows:
            cells = " | ".join(_cell(getattr(m, n)) for n in TABLE_METRICS)
            lines.append(f"| {backend} | {path} | {push} | {name} | {cells} | {m.settling_time_s:.1f} | {m.solver_failures} |")
        lines.append(f"| {backend} | {path} | {push} | P_or (ours) | {_ratios(case.p_or)} | | |")
        for controller in ("mpc", "anfis-mpc"):
            cells = " | ".join(_cell(case.paper[controller][n]) for n in TABLE_METRICS)
            lines.append(f"| paper | {path} | {push} | {controller} | {cells} | | |")
        lines.append(f"| paper | {path} | {push} | P_or (paper) | {_ratios(case.paper_p_or)} | | |")
    return "\n".join(lines)


def json_document(comparison) -> dict:
    """The comparison as the JSON document of ``--json``: every metric of every run, NaN as null."""
    cases = []
    for case in comparison.scenarios:
        backend, path, disturbed = case.scenario
        best = case.best
        cases.append(
            {
                "backend": backend,
                "path": path,
                "disturbance": disturbed,
                "mpc": finite_or_none(case.fixed.to_dict()),
                "anfis_mpc": finite_or_none(case.anfis.to_dict()),
                "best_fixed_q": None if best is None else {"q": best.q, **finite_or_none(best.metrics.to_dict())},
                "sweep": {f"{p.q:.6g}": finite_or_none(p.metrics.to_dict()) for p in case.sweep},
                "window_start_s": case.window_start_s,
                "p_or": {n: (r if math.isfinite(r) else None) for n, r in case.p_or.items()},
                "paper": case.paper,
            }
        )
    return {"wall_time_s": comparison.wall_time_s, "workers": comparison.workers, "cases": cases}
