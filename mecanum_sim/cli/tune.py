"""``mecanum-sim tune``: tune a controller's parameters with Optuna on training tasks and seeds, write a parameter file.

The study (:mod:`mecanum_sim.runs.tune`) runs on the rollout engine and is
kept in a JournalStorage file (``--study``), so ``--resume`` continues it; the
best trial's parameters go to ``--out`` (:mod:`mecanum_sim.runs.params`),
which ``rollout --params``, ``compare --params`` and ``evaluate CONTROLLER@FILE``
read. Both folders are created; every input is checked before a rollout runs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path as FilePath

from mecanum_sim.cli.args import add_engine_options, count, file_name, positive, progress_enabled
from mecanum_sim.cli.args import seed as seed_type
from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import protect_files

__all__ = ["DEFAULT_SEEDS", "add_parser", "run"]

#: Training seeds by default: apart from compare's and evaluate's 0..N-1 (N < 100), so their tables stay held-out.
DEFAULT_SEEDS = "100:104"
#: Largest budget [rollouts].
MAX_BUDGET = 1_000_000


def _seed_range(text: str) -> tuple[int, ...]:
    """An argparse type: ``A:B``, the seeds A..B-1 (Python's range), 0 <= A < B."""
    try:
        a, b = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"seeds must be 'A:B' (seeds A..B-1), e.g. {DEFAULT_SEEDS}, got {text!r}"
        ) from None
    if not 0 <= a < b or b - a > 1000:
        raise argparse.ArgumentTypeError(f"seeds 'A:B' need 0 <= A < B <= A + 1000, got {text!r}")
    return tuple(range(a, b))


def _space(text: str) -> tuple[str, float, float]:
    """An argparse type: ``NAME=LOW:HIGH``, a tuner range override."""
    name, _, bounds = text.partition("=")
    try:
        low, high = (float(v) for v in bounds.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--space must be 'NAME=LOW:HIGH' (e.g. weight_ratio_q=5:200), got {text!r}"
        ) from None
    return name.strip(), low, high


def add_parser(sub) -> None:
    """Add the ``tune`` command to the subparsers ``sub``."""
    t = sub.add_parser(
        "tune",
        help="tune a controller's parameters (Optuna TPE, seeded) for a budget of rollouts; write a parameter file",
        description=(
            "Tune CONTROLLER's parameters (its tuner ranges, see docs/tuning.md) with Optuna's seeded TPE "
            "sampler. A trial rolls the parameters out on every task x seed and scores the mean --objective; "
            "--budget counts rollouts (trials = budget // (tasks x seeds)), the same for every controller. "
            "The same --seed gives the same study."
        ),
    )
    t.add_argument(
        "controller", metavar="CONTROLLER", help="a registered controller with tuner ranges (mpc, anfis-mpc, pid, ...)"
    )
    _add_study_options(t)
    t.add_argument(
        "--out",
        type=file_name,
        default=None,
        metavar="FILE.json",
        help="parameter file to write (default: tuned/<controller>.json; folder created)",
    )
    t.add_argument(
        "--study",
        type=file_name,
        default=None,
        metavar="FILE",
        help="Optuna JournalStorage file of the study (default: --out with .journal instead of .json; folder created)",
    )
    t.add_argument(
        "--resume", action="store_true", help="continue the study in --study (the same setup) up to --budget"
    )
    add_engine_options(t, "rollouts of a trial")
    t.add_argument("--quiet", action="store_true", help="no progress bar and no line per trial")
    t.set_defaults(run=run)


def _add_study_options(t: argparse.ArgumentParser) -> None:
    """The options that define the study: budget, tasks, seeds, objective and window, space, sampler."""
    from mecanum_sim.runs.ensemble import WINDOW_START_S
    from mecanum_sim.runs.tune import OBJECTIVES

    t.add_argument(
        "--budget",
        type=count("budget", MAX_BUDGET),
        required=True,
        metavar="N",
        help="rollouts in total, trials x tasks x seeds (a resumed study's finished trials count)",
    )
    t.add_argument(
        "--tasks",
        default="paper_circle_nopush",
        help="comma-separated training tasks of the suite, e.g. paper_circle_nopush (MuJoCo) or "
        "paper_circle_nopush_kinematic (default: paper_circle_nopush)",
    )
    t.add_argument(
        "--seeds",
        type=_seed_range,
        default=_seed_range(DEFAULT_SEEDS),
        metavar="A:B",
        help=f"training seeds A..B-1 (default: {DEFAULT_SEEDS}, apart from compare's and evaluate's 0..N-1)",
    )
    t.add_argument(
        "--objective",
        choices=OBJECTIVES,
        default="dl_peak",
        help="metric minimised, mean over tasks x seeds, over t >= --window-start (dl in cm, dphi in 0.01 rad; "
        "a+b: their sum; default: dl_peak, the peak distance error)",
    )
    t.add_argument(
        "--window-start",
        type=float,
        default=WINDOW_START_S,
        metavar="S",
        help=f"start of the scored window [s] (default: {WINDOW_START_S:g}, compare's; 0: the whole run)",
    )
    t.add_argument(
        "--duration", type=positive("duration"), default=None, help="episode length [s] (default: the task's, 30)"
    )
    t.add_argument(
        "--space",
        type=_space,
        action="append",
        default=None,
        metavar="NAME=LOW:HIGH",
        help="override one tuner range (repeatable; log scale and integer kind kept)",
    )
    t.add_argument("--seed", type=seed_type, default=0, help="seed of the sampler, an integer >= 0 (default: 0)")
    t.add_argument(
        "--startup-trials",
        type=count("startup trials", 1000),
        default=5,
        metavar="K",
        help="random trials before TPE models the history (default: 5)",
    )


def _setup(args: argparse.Namespace):
    from mecanum_sim.runs.params import search_space
    from mecanum_sim.runs.tune import TuneSetup
    from mecanum_sim.task.suite import task

    overrides = {}
    for name, low, high in args.space or ():
        if name in overrides:
            raise ConfigError(f"--space names {name!r} twice")
        overrides[name] = (low, high)
    tasks = [task(n.strip()).name for n in args.tasks.split(",") if n.strip()]
    return TuneSetup(
        controller=args.controller,
        tasks=tuple(dict.fromkeys(tasks)),
        seeds=args.seeds,
        space=search_space(args.controller, overrides),
        objective=args.objective,
        window_start_s=args.window_start,
        duration_s=args.duration,
        seed=args.seed,
        startup_trials=args.startup_trials,
    )


def _outputs(args: argparse.Namespace) -> tuple[FilePath, FilePath]:
    """The parameter file and the study file, their folders created, checked writable and distinct."""
    from mecanum_sim.io.files import check_output_file, probe_folder
    from mecanum_sim.runs.tune import check_study_file

    out = FilePath(args.out if args.out is not None else f"tuned/{args.controller}.json")
    study = FilePath(args.study) if args.study is not None else out.with_suffix(".journal")
    protect_files({"--out": out, "--study": study})
    check_study_file(study, args.resume)
    for file in (out, study):
        try:
            file.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"cannot create folder {str(file.parent)!r}: {exc.strerror or exc}") from None
    check_output_file(out, "parameter file")
    if study.exists() and not study.is_file():
        raise ConfigError(f"study file {str(study)!r} is not a regular file")
    probe_folder(study.parent, f"study file {str(study)!r}")
    return out, study


def _tuned_record(setup, result, study: FilePath) -> dict:
    """The ``tuned`` entry of the parameter file: the setup, what was spent and found, the versions."""
    import datetime

    import optuna

    from mecanum_sim.runs.versions import versions

    return {
        **setup.record(),
        "budget_rollouts": result.trials * setup.rollouts_per_trial,
        "rollouts_per_trial": setup.rollouts_per_trial,
        "trials": result.trials,
        "best_trial": result.best_trial,
        "best_value": result.value,
        "best_per_task": result.per_task,
        "sampler": "optuna.samplers.TPESampler",
        "study": os.fspath(study),
        "finished_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "versions": {**versions(), "optuna": optuna.__version__},
    }


def run(args: argparse.Namespace) -> int:
    """Run the ``tune`` command; returns the exit code."""
    from tqdm import tqdm

    from mecanum_sim.runs.engine import make_engine
    from mecanum_sim.runs.params import write_params
    from mecanum_sim.runs.tune import trial_count, tune

    setup = _setup(args)
    n_trials = trial_count(args.budget, setup)
    out, study = _outputs(args)
    loud = not args.quiet
    if loud:
        print(
            f"tune {setup.controller}: {n_trials} trials x {len(setup.tasks)} task(s) x {len(setup.seeds)} seed(s) "
            f"= {n_trials * setup.rollouts_per_trial} rollouts; {setup.objective} over t >= {setup.window_start_s:g} s"
        )

    def on_trial(number: int, index: int, total: int, value: float, best: float) -> None:
        if loud:
            line = f"trial #{number} ({index + 1}/{total}): {setup.objective} {value:.4g} (best {best:.4g})"
            tqdm.write(line, file=sys.stdout)

    start = time.perf_counter()
    try:
        with make_engine(args.engine, workers=args.workers, address=args.ray_address) as engine:
            result = tune(
                setup,
                args.budget,
                study,
                engine,
                resume=args.resume,
                progress=progress_enabled(args),
                on_trial=on_trial,
            )
    except KeyboardInterrupt:
        if study.is_file():
            print(
                f"mecanum-sim tune: the finished trials are kept in {str(study)!r}; continue with --resume",
                file=sys.stderr,
            )
        raise
    write_params(out, setup.controller, result.params, _tuned_record(setup, result, study))
    shown = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in result.params.items())
    print(
        f"best: trial #{result.best_trial} of {result.trials}, {setup.objective} {result.value:.4g} with {shown}; "
        f"{result.rollouts_run} rollouts run in {time.perf_counter() - start:.1f} s wall"
    )
    print(f"parameter file: {out}  (use: mecanum-sim rollout --params {out}, evaluate {setup.controller}@{out})")
    return 0
