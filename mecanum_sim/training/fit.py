"""Training the ANFIS on labelled data (:mod:`mecanum_sim.training.labelling`) and writing ``anfis_<path>.json``.

By default 8 bell MFs per input (64 rules, as the paper), hybrid learning with a relative ridge of 1e-3, 150 epochs
(Table 2) and every fifth run held out as checking data; ``docs/anfis.md`` gives the reasons.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path as FilePath

import numpy as np

from controllers.anfis import ANFIS
from controllers.mpc import MPCConfig
from mecanum_sim.io.files import atomic_output
from mecanum_sim.runs.versions import versions
from mecanum_sim.task.paths import get_path
from mecanum_sim.training.labelling import LabelConfig, TrainingData, collect


@dataclass(frozen=True)
class TrainConfig:
    """How the ANFIS is trained on the collected data."""

    n_mfs: int = 8
    mf_type: str = "bell"
    method: str = "hybrid"
    epochs: int = 150
    check_every: int = 5
    lse_ridge: float = 1e-3


def train_single_threaded(data: TrainingData, cfg: TrainConfig = TrainConfig()) -> tuple[ANFIS, dict]:
    """:func:`train` in a one-process :class:`~mecanum_sim.runs.engine.LocalEngine` with one BLAS thread.

    The least squares' sums depend on BLAS's thread count, so only this makes the files reproducible byte for byte.
    """
    from mecanum_sim.runs.engine.local import LocalEngine

    with LocalEngine(workers=1) as engine:
        (result,) = engine.map(_train_job, [(data, cfg)], progress=False, desc="training")
    return result


def _train_job(job: tuple[TrainingData, TrainConfig]) -> tuple[ANFIS, dict]:
    return train(*job)


def train(data: TrainingData, cfg: TrainConfig = TrainConfig()) -> tuple[ANFIS, dict]:
    """Train the ANFIS on ``data``; returns it and a summary of the training (errors, sizes, settings)."""
    check = (data.run % cfg.check_every) == cfg.check_every - 1 if cfg.check_every > 1 else np.zeros(len(data.q), bool)
    Xt, yt = data.X[~check], data.q[~check]
    # The universe of discourse is the training range: inputs beyond it are saturated
    # (ANFISMPCController does the same), so linear consequents never extrapolate.
    lo, hi = Xt.min(axis=0), Xt.max(axis=0)
    X_all = np.clip(data.X, lo, hi)
    model = ANFIS.from_data(
        Xt, cfg.n_mfs, mf_type=cfg.mf_type, y=yt, lse_ridge=cfg.lse_ridge, input_names=["dl", "dphi"], output_name="q"
    )
    model.metadata["input_range"] = np.stack([lo, hi], axis=1).tolist()
    kwargs = {"X_check": X_all[check], "y_check": data.q[check]} if check.any() else {}
    hist = model.fit(Xt, yt, epochs=cfg.epochs, method=cfg.method, lse_ridge=cfg.lse_ridge, **kwargs)
    pred = np.asarray(model.predict(X_all))
    summary = {
        "train_rmse": float(np.sqrt(np.mean((pred[~check] - yt) ** 2))),
        "check_rmse": float(np.sqrt(np.mean((pred[check] - data.q[check]) ** 2))) if check.any() else None,
        "best_epoch": int(hist.best_epoch),
        "epochs_run": int(hist.epochs_run),
        "train_samples": int((~check).sum()),
        "check_samples": int(check.sum()),
        "label_std": float(np.std(data.q)),
        "train_config": asdict(cfg),
    }
    return model, summary


def train_and_save(
    path_name: str,
    out: str | os.PathLike,
    label_cfg: LabelConfig = LabelConfig(),
    train_cfg: TrainConfig = TrainConfig(),
    mpc_config: MPCConfig = MPCConfig(),
    engine=None,
    progress: bool = False,
    data_csv: str | os.PathLike | None = None,
    store=None,
) -> tuple[FilePath, dict]:
    """Collect, train and write the ANFIS file ``out`` atomically (no default: nothing writes into the package).

    Same seed, same file. ``engine``, ``progress`` and ``store`` go to :func:`~mecanum_sim.training.labelling.collect`;
    ``data_csv`` also writes the labelled data. Returns the written file and the training summary.
    """
    import mecanum_sim

    path = get_path(path_name)
    data = collect(path_name, label_cfg, mpc_config, engine, progress, store)
    model, summary = train_single_threaded(data, train_cfg)
    target = FilePath(out)
    metadata = {
        "path": path_name,
        "q_range": list(path.q_range),
        "labelling": {
            "rule": "geometric mean of the candidate q whose kinematic lookahead error is within tie tolerance "
            "of the best (mecanum_sim.training)",
            **asdict(label_cfg),
        },
        "mpc_config": {k: v for k, v in asdict(mpc_config).items()},
        "data_size": int(len(data.q)),
        "training": summary,
        "mecanum_sim_version": mecanum_sim.__version__,
        # What the labels depend on; the source digest is left out so an unrelated edit does not change the file.
        "versions": {k: v for k, v in versions().items() if k != "source"},
        "command": f"mecanum-sim train-anfis --path {path_name} --seed {label_cfg.seed} --backend {label_cfg.backend}",
    }
    with atomic_output(target, "ANFIS file") as tmp:
        model.save(tmp, metadata=metadata)
    if data_csv is not None:
        data.save_csv(data_csv)
    return target, {**summary, "data_size": int(len(data.q)), "file": str(target)}
