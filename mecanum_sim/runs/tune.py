"""Tune a controller's parameters with Optuna's TPE sampler on training tasks and seeds, for a budget of rollouts.

A *trial* is one parameter set; its value is the mean, over every training
task x training seed, of one tracking metric over ``t >= window_start_s``
(default ``dl_peak`` [cm] from 15 s, what ``compare`` scores), lower is better;
a rollout that ends early scores :data:`FAILED_SCORE`. The *budget* counts
rollouts: ``trials = budget // (tasks x seeds)`` for every controller. Trials
run one after another (a trial's rollouts in parallel on the engine), trial
``i`` sampled by ``TPESampler(seed=derive(seed, i))`` from the complete trials
before it: a study depends only on its setup and seed, on any engine, resumed
or not. The study is an Optuna JournalStorage file (one writer at a time)
that holds its setup; a resume must give the same setup.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.experiments import RolloutSpec, rescore, run_spec
from mecanum_sim.runs.params import integer_range
from mecanum_sim.runs.store import job

__all__ = [
    "FAILED_SCORE",
    "OBJECTIVES",
    "ScoreJob",
    "TuneResult",
    "TuneSetup",
    "check_study_file",
    "score",
    "trial_count",
    "tune",
]

#: Metrics a study can minimise over the window (dl in cm, dphi in 0.01 rad; ``a+b``: their sum, equal weights).
OBJECTIVES = (
    *("dl_peak", "dl_rms", "dl_peak_to_peak", "dphi_peak", "dphi_rms", "dphi_peak_to_peak"),
    *("dl_peak+dphi_peak", "dl_rms+dphi_rms"),
)
#: Score of a rollout that ends early: above any finished run's (dl < 200 cm before off-path, |dphi| <= 100 pi).
FAILED_SCORE = 1000.0
_STUDY = "mecanum-sim-tune"


@dataclass(frozen=True)
class TuneSetup:
    """What defines a study (the budget only says how far it runs).

    Attributes:
        controller: A registered controller with tuner ranges.
        tasks: Training task names (:data:`mecanum_sim.task.suite.TASKS`).
        seeds: Training seeds.
        space: ``name -> (low, high, log)``, integer bounds for an integer parameter.
        objective: One of :data:`OBJECTIVES`.
        window_start_s: Start of the scored window [s].
        duration_s: Episode length [s] (None: each task's own).
        seed: Seed of the sampler.
        startup_trials: Random trials before TPE models the history.
    """

    controller: str
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    space: dict[str, tuple[float, float, bool]]
    objective: str = "dl_peak"
    window_start_s: float = 15.0
    duration_s: float | None = None
    seed: int = 0
    startup_trials: int = 5

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"unknown objective {self.objective!r}; valid: {', '.join(OBJECTIVES)}")
        if not self.tasks or not self.seeds:
            raise ConfigError("a study needs at least one training task and one training seed")
        if not (isinstance(self.startup_trials, int) and self.startup_trials >= 1):
            raise ConfigError(f"startup trials must be an integer >= 1, got {self.startup_trials!r}")
        for spec in self.rollouts({}):
            if not 0.0 <= self.window_start_s < spec.duration:
                raise ConfigError(f"window start {self.window_start_s:g} s must be in [0, {spec.duration:g}) s")

    def rollouts(self, params: Mapping[str, Any]) -> list[RolloutSpec]:
        """A trial's rollouts: every training task (its env keyword arguments) x training seed, in that order."""
        from mecanum_sim.task.suite import task

        length = {} if self.duration_s is None else {"duration": self.duration_s}
        try:
            return [
                RolloutSpec(controller=self.controller, params=dict(params), seed=s, **{**task(t).kwargs, **length})
                for t in self.tasks
                for s in self.seeds
            ]
        except TypeError as exc:  # an env option a rollout spec does not have
            raise ConfigError(f"these tasks cannot be tuned on: {exc}") from None

    def record(self) -> dict:
        """The setup as plain JSON values (stored with the study, compared on resume)."""
        doc = asdict(self)
        doc.update(tasks=list(self.tasks), seeds=list(self.seeds), space={k: list(v) for k, v in self.space.items()})
        return doc

    @property
    def rollouts_per_trial(self) -> int:
        """Training tasks x training seeds."""
        return len(self.tasks) * len(self.seeds)


def trial_count(budget: int, setup: TuneSetup) -> int:
    """Trials a budget of rollouts buys: ``budget // (tasks x seeds)`` (at least one trial's worth needed)."""
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < setup.rollouts_per_trial:
        raise ConfigError(
            f"budget must be an integer number of rollouts >= one trial's {setup.rollouts_per_trial} "
            f"({len(setup.tasks)} task(s) x {len(setup.seeds)} seed(s)), got {budget!r}"
        )
    return budget // setup.rollouts_per_trial


@dataclass(frozen=True)
class ScoreJob:
    """One rollout of a trial: the spec, the scored metric and its window start [s]."""

    spec: RolloutSpec
    objective: str
    window_start_s: float


@job("mecanum_sim.tune.score")
def score(item: ScoreJob) -> dict:
    """Engine job: the rollout's metric over the window, and its score (:data:`FAILED_SCORE` if it ended early)."""
    result = run_spec(item.spec)
    metrics = rescore(result, item.window_start_s).to_dict()
    value = float(sum(metrics[name] for name in item.objective.split("+")))
    finished = result.termination_reason == "duration" and math.isfinite(value)
    return {"metric": value, "score": value if finished else FAILED_SCORE, "termination": result.termination_reason}


@dataclass(frozen=True)
class TuneResult:
    """A study's outcome.

    Attributes:
        params: The best trial's parameters.
        value: Its objective value.
        best_trial: Its number in the study.
        trials: Complete trials in the study.
        rollouts_run: Rollouts run by this call (a resume does not repeat finished trials).
        per_task: Best trial's mean score per training task.
    """

    params: dict[str, Any]
    value: float
    best_trial: int
    trials: int
    rollouts_run: int
    per_task: dict[str, float]


def _optuna():
    try:
        import optuna
    except ImportError:
        raise ConfigError("mecanum-sim tune needs Optuna: pip install 'mecanum-sim[tune]'") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _distributions(optuna, space: Mapping[str, tuple[float, float, bool]]) -> dict:
    kinds = optuna.distributions.IntDistribution, optuna.distributions.FloatDistribution
    return {n: kinds[not integer_range(lo, hi)](lo, hi, log=log) for n, (lo, hi, log) in space.items()}


def check_study_file(file: str | os.PathLike, resume: bool) -> bool:
    """Whether ``file`` exists, after checking it may (``resume``) or may not; :class:`ConfigError` otherwise."""
    exists = os.path.exists(file)
    if exists and not resume:
        raise ConfigError(f"study file {str(file)!r} exists; continue it with --resume or choose another --study")
    if resume and not exists:
        raise ConfigError(f"--resume: study file {str(file)!r} does not exist; drop --resume to start a study")
    return exists


@contextmanager
def _one_writer(file: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive lock on the study file (created if missing): a second tuner would fail this one's trial."""
    import fcntl

    with open(file, "a") as handle:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ConfigError(f"study file {str(file)!r} is in use by another tuner; wait for it") from None
        yield


def _open_study(optuna, setup: TuneSetup, file: str | os.PathLike, exists: bool):
    """The study in ``file``: new, or resumed (same setup) with a killed run's running trial failed."""
    try:  # the storage replays the file's log; AssertionError is Optuna's answer to an unknown entry
        storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(os.fspath(file)))
        study = optuna.load_study(study_name=_STUDY, storage=storage) if exists else None
    except (KeyError, ValueError, TypeError, AssertionError) as exc:
        raise ConfigError(f"{str(file)!r} holds no study of `mecanum-sim tune` ({type(exc).__name__})") from None
    if study is None:
        study = optuna.create_study(study_name=_STUDY, storage=storage, direction="minimize")
        study.set_user_attr("setup", setup.record())
        return study
    stored = study.user_attrs.get("setup", {})
    differ = "; ".join(
        f"{k}: study {stored.get(k)!r}, now {v!r}" for k, v in setup.record().items() if stored.get(k) != v
    )
    if differ:
        raise ConfigError(f"--resume: study {str(file)!r} was made with another setup ({differ})")
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(trial.number, state=optuna.trial.TrialState.FAIL)  # a killed run's trial
    return study


def _complete(optuna, study) -> list:
    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def _run_trial(engine, setup: TuneSetup, params: dict, on_rollout: Callable[[], None]) -> tuple[float, dict]:
    """Mean score of ``params`` over the training rollouts, and the mean per task."""
    jobs = [ScoreJob(spec, setup.objective, setup.window_start_s) for spec in setup.rollouts(params)]
    scores = np.zeros(len(jobs))
    for done in engine.imap_unordered(score, jobs, progress=False, desc="rollouts"):
        scores[done.index] = done.result["score"]
        on_rollout()
    per_task = dict(zip(setup.tasks, (float(v) for v in scores.reshape(len(setup.tasks), -1).mean(axis=1))))
    return float(np.mean(scores)), per_task


def tune(
    setup: TuneSetup,
    budget: int,
    study_file: str | os.PathLike,
    engine,
    *,
    resume: bool = False,
    progress: bool = True,
    on_trial: Callable[[int, int, int, float, float], None] | None = None,
) -> TuneResult:
    """Run (or continue) the study of ``setup`` in ``study_file`` until it has ``budget``'s trials.

    Args:
        setup: The study's definition.
        budget: Rollouts in total (:func:`trial_count`), including those of trials already in the study.
        study_file: The JournalStorage file.
        engine: A :class:`~mecanum_sim.runs.engine.Engine` for the rollouts.
        resume: Continue the study in an existing file (its setup must equal ``setup``).
        progress: Draw a progress bar over the rollouts to run.
        on_trial: Called after each trial with (Optuna trial number, complete trials before it, trials, value, best).
    """
    from mecanum_sim.runs.engine.progress import progress_bar

    optuna = _optuna()
    n_trials = trial_count(budget, setup)
    distributions = _distributions(optuna, setup.space)
    exists = check_study_file(study_file, resume)
    with _one_writer(study_file):
        study = _open_study(optuna, setup, study_file, exists)
        todo = max(0, n_trials - len(_complete(optuna, study)))
        bar = progress_bar(todo * setup.rollouts_per_trial, desc="rollouts", quiet=not progress)
        with bar:
            for _ in range(todo):
                index = len(_complete(optuna, study))
                trial_seed = int(np.random.SeedSequence([setup.seed, index]).generate_state(1)[0])
                study.sampler = optuna.samplers.TPESampler(seed=trial_seed, n_startup_trials=setup.startup_trials)
                trial = study.ask(distributions)
                try:
                    value, per_task = _run_trial(engine, setup, trial.params, lambda: bar.update(1))
                except BaseException:
                    study.tell(trial, state=optuna.trial.TrialState.FAIL)
                    raise
                trial.set_user_attr("per_task", per_task)
                study.tell(trial, value)
                if on_trial is not None:
                    on_trial(trial.number, index, n_trials, value, study.best_value)
        best, trials = study.best_trial, len(_complete(optuna, study))
    per_task = dict(best.user_attrs.get("per_task", {}))
    ran = todo * setup.rollouts_per_trial
    return TuneResult(dict(best.params), float(best.value), best.number, trials, ran, per_task)
