"""``mecanum-sim verdicts``: a candidate against every other arm on paired seeds, Holm-corrected, in every window."""

from __future__ import annotations

import argparse
import contextlib
import time

from mecanum_sim.cli.args import add_engine_options, progress_enabled
from mecanum_sim.cli.report import write_json, write_text
from mecanum_sim.errors import ConfigError

DEFAULT_ARMS = "anfis-mpc,mpc"


def add_parser(sub) -> None:
    """Add the ``verdicts`` command to the subparsers ``sub``."""
    c = sub.add_parser(
        "verdicts",
        help="a candidate controller against every other arm: paired seeds, Holm-corrected, every scoring window",
        description=(
            "Runs every arm in every cell (backend x path x push x feedback) on the same seeds and compares the "
            "first arm with each other one: P_or of the means (Eq. 32) with a paired bootstrap CI and the win rate, "
            "for the dl and dphi peak and RMS from --window, and the dl peak from 5, 10 and 15 s and the whole-run "
            "dl RMS. Every test of the table is corrected together (Holm-Bonferroni); * marks significance "
            "after the correction. "
            "q=<value> arms are the fixed MPC at that q: the best of them is picked on half the seeds and reported on "
            "the other half, over --splits random splits, to show how stable that choice is."
        ),
    )
    c.add_argument("--backend", default="mujoco", help="comma-separated backends (default: mujoco)")
    c.add_argument(
        "--paths", default="circle,infinity", help="comma-separated paths, e.g. procedural:3 (default: circle,infinity)"
    )
    c.add_argument(
        "--push", choices=("both", "no", "yes"), default="both", help="cells with the push, without, or both"
    )
    c.add_argument("--feedback", default="truth", help="comma-separated: truth, odometry, odometry_gyro, ekf")
    c.add_argument(
        "--arms",
        default=DEFAULT_ARMS,
        help="comma-separated arms, the candidate first: CONTROLLER[@PARAMS.json][+ANFIS_DIR] or q=<value>",
    )
    c.add_argument("--seeds", default="0:12", metavar="A:B", help="seeds A..B-1, paired across arms (default: 0:12)")
    c.add_argument("--randomization", default="default", help="scenario draws per seed: default, physical or none")
    c.add_argument("--duration", type=float, default=30.0, help="episode length [s] (default: 30)")
    c.add_argument("--window", default="from 15 s", help="the main scoring window (default: 'from 15 s')")
    c.add_argument("--splits", type=int, default=20, help="random splits of the best-fixed-q selection (default: 20)")
    c.add_argument("--store", metavar="FILE.jsonl", help="append every rollout's metrics here (resumable)")
    c.add_argument("--resume", action="store_true", help="continue the sweep in --store")
    c.add_argument("--json", metavar="FILE", help="write the tables as JSON")
    c.add_argument("--markdown", metavar="FILE", help="write the tables as Markdown")
    c.add_argument(
        "--headline", metavar="FILE", help="write the one-table summary (the README's) as Markdown ('-': stdout)"
    )
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    add_engine_options(c, "rollouts")
    c.set_defaults(run=run)


def parse_seeds(text: str) -> list[int]:
    """``A:B`` -> [A, ..., B-1] (at least 4 seeds: the selection needs 2 per half)."""
    a, colon, b = text.partition(":")
    try:
        first, last = (int(a), int(b)) if colon else (0, int(a))
    except ValueError:
        raise ConfigError(f"--seeds must be A:B (seeds A..B-1) or a count, got {text!r}") from None
    if first < 0 or last - first < 4 or last - first > 1000:
        raise ConfigError(
            f"--seeds {text!r}: give 4 to 1000 non-negative seeds, A:B with 0 <= A and B - A in [4, 1000]"
        )
    return list(range(first, last))


def _names(text: str, what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError(f"--{what} is empty")
    if len(set(names)) != len(names):
        raise ConfigError(f"--{what} names one twice: {text!r}")
    return names


def _jobs(args: argparse.Namespace):
    from mecanum_sim.runs.experiments import RolloutSpec, make_env
    from mecanum_sim.runs.verdicts import VerdictCell, parse_arm, verdict_jobs
    from mecanum_sim.sensing import FEEDBACK_MODES

    feedback = _names(args.feedback, "feedback")
    for f in feedback:
        if f not in FEEDBACK_MODES:
            raise ConfigError(f"unknown feedback {f!r}; valid: {', '.join(FEEDBACK_MODES)}")
    pushes = {"both": (False, True), "no": (False,), "yes": (True,)}[args.push]
    cells = [
        VerdictCell(b, p, pushed, f)
        for b in _names(args.backend, "backend")
        for p in _names(args.paths, "paths")
        for pushed in pushes
        for f in feedback
    ]
    arms = [parse_arm(a) for a in _names(args.arms, "arms")]
    if len(arms) < 2:
        raise ConfigError("--arms needs the candidate and at least one arm to compare it with")
    base = RolloutSpec(duration=args.duration, randomization=args.randomization)
    jobs = verdict_jobs(cells, arms, parse_seeds(args.seeds), base)
    seen = set()
    for cell, _, _, spec in jobs:  # every cell's scenario is checked before anything runs
        if cell not in seen:
            seen.add(cell)
            make_env(spec)
    return jobs, arms[0].label


def _protect(args: argparse.Namespace, jobs) -> None:
    """Refuse an output that is another output or an input (store, parameter files, ANFIS files, CSV paths)."""
    from mecanum_sim.io.files import check_output_file, protect_files

    read = {"parameter file": [], "ANFIS file": [], "--paths": []}
    for arm in _names(args.arms, "arms"):
        head = arm.partition("+")[0]
        if "@" in head:
            read["parameter file"].append(head.partition("@")[2])
    for _, _, _, spec in jobs:
        if spec.anfis:
            read["ANFIS file"].append(spec.anfis)
        if str(spec.path).lower().endswith(".csv"):
            read["--paths"].append(str(spec.path))
    read = {k: sorted(set(v)) for k, v in read.items()}
    outputs = {"--json": args.json, "--markdown": args.markdown, "--headline": args.headline, "--store": args.store}
    protect_files({k: v for k, v in outputs.items() if v != "-"}, read)
    for file in (args.json, args.markdown, args.headline):
        if file and file != "-":
            check_output_file(file, "output")


def run(args: argparse.Namespace) -> int:
    """Run the ``verdicts`` command; returns the exit code."""
    from mecanum_sim.runs.engine import make_engine
    from mecanum_sim.runs.store import ResultStore, task_name
    from mecanum_sim.runs.verdicts import WINDOWS, analyse, verdict_metrics

    if args.window not in WINDOWS:
        raise ConfigError(f"--window {args.window!r}; valid: {', '.join(WINDOWS)}")
    if args.resume and not args.store:
        raise ConfigError("--resume continues the sweep in --store FILE; give --store")
    if not 1 <= args.splits <= 1000:
        raise ConfigError(f"--splits must be in [1, 1000], got {args.splits}")
    if args.duration < max(WINDOWS.values()) + 5.0:
        raise ConfigError(
            f"--duration {args.duration:g} s leaves no scoring window: the latest window starts at "
            f"{max(WINDOWS.values()):g} s, so give --duration >= {max(WINDOWS.values()) + 5:g} s"
        )
    jobs, candidate = _jobs(args)
    _protect(args, jobs)
    start = time.perf_counter()
    store = ResultStore(args.store, resume=args.resume) if args.store else contextlib.nullcontext()
    with make_engine(args.engine, workers=args.workers, address=args.ray_address) as engine, store as opened:
        if opened is not None:
            opened.check_task(task_name(verdict_metrics), {"windows": dict, "termination_reason": str})
        held = len(opened) if opened is not None else 0
        results = engine.map(
            verdict_metrics, [spec for *_, spec in jobs], progress=progress_enabled(args), desc="rollouts", store=opened
        )
        ran = len(opened) - held if opened is not None else len(jobs)
    report = analyse(jobs, results, candidate, args.window, args.splits)
    text = markdown(report)
    print(text)
    print(f"{len(jobs)} rollouts ({ran} run) in {time.perf_counter() - start:.1f} s wall")
    if args.markdown:
        write_text(args.markdown, text + "\n", "Markdown tables")
    if args.headline:
        write_text(args.headline, headline(report) + "\n", "Markdown table")
    if args.json:
        write_json(args.json, _plain(report))
    return 0


def _pct(c, significant: bool) -> str:
    return f"{100 * c.p_or:+.0f}%{'*' if significant else ''}"


def _verdict_lines(report: dict) -> list[str]:
    """The Holm-corrected verdict rows: main window per metric, then the dl peak's window sensitivity."""
    w = report["window"]
    lines = [
        "",
        "P_or = (baseline - candidate) / baseline of the means (> 0: the candidate's error is smaller), "
        f"win = share of seeds it is better; * = significant after Holm-Bonferroni over all "
        f"{len(report['verdicts'])} tests of this table.",
        "",
        "| cell | candidate vs | dl peak | dphi peak | dl RMS | dphi RMS | dl peak from 5/10/15 s, dl RMS whole run |",
        "|---|---|---|---|---|---|---|",
    ]
    index = {(v.cell, v.baseline, v.window, v.metric): v for v in report["verdicts"]}
    for cell, base in dict.fromkeys((v.cell, v.baseline) for v in report["verdicts"]):
        keys = [(cell, base, w, m) for m in ("dl_peak", "dphi_peak", "dl_rms", "dphi_rms")]
        keys += [(cell, base, x, "dl_peak") for x in ("from 5 s", "from 10 s", "from 15 s")]
        if not all(k in index for k in keys + [(cell, base, "whole run", "dl_rms")]):
            lines.append(f"| {cell} | {base} | baseline error 0 in some window: no P_or |  |  |  |  |")
            continue
        main = [index[(cell, base, w, m)] for m in ("dl_peak", "dphi_peak", "dl_rms", "dphi_rms")]
        cols = [
            f"{_pct(v.comparison, v.significant)} [{100 * v.comparison.p_or_ci.low:+.0f}, "
            f"{100 * v.comparison.p_or_ci.high:+.0f}] win {100 * v.comparison.win_rate:.0f}%"
            for v in main
        ]
        windows = [index[(cell, base, x, "dl_peak")] for x in ("from 5 s", "from 10 s", "from 15 s")]
        windows.append(index[(cell, base, "whole run", "dl_rms")])
        lines.append(
            f"| {cell} | {base} | "
            + " | ".join(cols)
            + " | "
            + " / ".join(_pct(v.comparison, v.significant) for v in windows)
            + " |"
        )
    return lines


def markdown(report: dict) -> str:
    """The report as Markdown: arm means, the Holm-corrected verdicts, the selection's stability."""
    w = report["window"]
    lines = [
        f"Seeds {report['seeds'][0]}..{report['seeds'][-1]} (N = {len(report['seeds'])} per arm, paired); "
        f"dl in cm, dphi in 0.01 rad, scored {w}; mean [95 % BCa CI] of the true error.",
        "",
        "| cell | arm | dl peak | dphi peak | believed dl peak | estimate error peak [cm] | failed |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["summaries"]:
        dl, dp = r["dl_peak"], r["dphi_peak"]
        believed = "truth" if r["belief_dl_peak"] is None else f"{r['belief_dl_peak']:.3g}"
        lines.append(
            f"| {r['cell']} | {r['arm']} | {dl.mean:.3g} [{dl.ci.low:.3g}, {dl.ci.high:.3g}] | "
            f"{dp.mean:.3g} [{dp.ci.low:.3g}, {dp.ci.high:.3g}] | {believed} | {r['estimate_error_peak_cm']:.3g} | "
            f"{r['failed']} |"
        )
    lines += _verdict_lines(report)
    if report["selection"]:
        lines += [
            "",
            "Best fixed q (dl peak), picked on a random half of the seeds, reported on the other half:",
            "",
            "| cell | most often | wins | reported dl peak, mean over splits [min, max] |",
            "|---|---|---|---|",
        ]
        for cell, s in report["selection"].items():
            wins = ", ".join(f"{k} {100 * v:.0f}%" for k, v in sorted(s["wins"].items(), key=lambda kv: -kv[1]))
            r = s["reported"]
            lines.append(
                f"| {cell} | {s['most_often']} | {wins} | {sum(r) / len(r):.3g} [{min(r):.3g}, {max(r):.3g}] |"
            )
    return "\n".join(lines)


def headline(report: dict) -> str:
    """One table: each arm's mean true dl and dphi peak per cell; * where it differs from the candidate after Holm."""
    arms = list(dict.fromkeys(r["arm"] for r in report["summaries"]))
    w = report["window"]
    index = {(v.cell, v.baseline, v.metric): v for v in report["verdicts"] if v.window == w}
    lines = [
        f"Mean true dl peak [cm] / dphi peak [0.01 rad] {w}, N = {len(report['seeds'])} paired seeds "
        f"({report['seeds'][0]}..{report['seeds'][-1]}); * = differs from {arms[0]} after Holm-Bonferroni over "
        f"all {len(report['verdicts'])} tests of the table; in brackets: the dl peak {arms[0]} believed.",
        "",
        "| cell | " + " | ".join(arms) + " |",
        "|---|" + "---|" * len(arms),
    ]
    rows: dict[str, dict[str, dict]] = {}
    for r in report["summaries"]:
        rows.setdefault(r["cell"], {})[r["arm"]] = r
    for cell, by_arm in rows.items():
        first = by_arm[arms[0]]
        believed = "" if first["belief_dl_peak"] is None else f" ({first['belief_dl_peak']:.2f})"
        cols = [f"{first['dl_peak'].mean:.2f} / {first['dphi_peak'].mean:.2f}{believed}"]
        for a in arms[1:]:
            marks = [
                "*" if (v := index.get((cell, a, m))) is not None and v.significant else ""
                for m in ("dl_peak", "dphi_peak")
            ]
            cols.append(f"{by_arm[a]['dl_peak'].mean:.2f}{marks[0]} / {by_arm[a]['dphi_peak'].mean:.2f}{marks[1]}")
        lines.append(f"| {cell} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def _plain(report: dict) -> dict:
    from mecanum_sim.runs.store import plain

    return plain({**report, "verdicts": [v.__dict__ for v in report["verdicts"]]})
