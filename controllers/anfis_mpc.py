"""ANFIS-MPC (the paper's Sec. 3.3, Fig. 5): the MPC with its weight ratio q chosen every step by an ANFIS.

The ANFIS sees the Eq. 29 errors ``dl = 100 |p_ref,k - p|`` [cm] and ``dphi = 100 wrap(phi_ref,k - phi)``
[0.01 rad], saturated to the range it was trained on (``metadata["input_range"]``); its output, clipped to the path's
closed q range, is the q of Q_i = diag(q, q, 1) (Eq. 30) the MPC solves with.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from controllers.anfis import ANFIS
from controllers.anfis.parameters import check_input_range
from controllers.mpc import MPCConfig, MPCController, MPCStep
from controllers.mpc.config import WEIGHT_RATIO_Q_RANGE
from controllers.mpc.controller import MPCSnapshot
from controllers.se2 import tracking_errors
from controllers.types import ControllerConfigError, ControllerError


def paper_errors(pose: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """The paper's Eq. 29 ``(dl, dphi)``: 100 x :func:`controllers.se2.tracking_errors` of pose against reference."""
    distance, heading = tracking_errors(pose, reference)
    return 100.0 * distance, 100.0 * heading


@dataclass(frozen=True)
class ANFISMPCStep:
    """One ANFIS-MPC step: the MPC's report (``mpc``) plus the ANFIS inputs, its raw output and its time [s]."""

    u: np.ndarray
    q: float
    q_raw: float
    dl: float
    dphi: float
    ok: bool
    status: str
    iterations: int
    solve_time_s: float
    predicted_poses: np.ndarray
    anfis_time_s: float
    mpc: MPCStep


class ANFISMPCController:
    """MPC whose weight ratio q is picked every step by a trained ANFIS from (dl, dphi).

    Args:
        wheel_to_body: The 3 x n matrix M, body twist = M u.
        anfis: A trained 2-input :class:`~controllers.anfis.ANFIS` (dl, dphi), or the path of its JSON file.
        q_range: (low, high) the ANFIS output is clipped to, within ``WEIGHT_RATIO_Q_RANGE``.
        config: The MPC's configuration; its ``weight_ratio_q`` is unused.
    """

    name = "anfis-mpc"

    def __init__(
        self,
        wheel_to_body: ArrayLike,
        anfis: ANFIS | str | Path,
        q_range: tuple[float, float],
        config: MPCConfig | None = None,
    ) -> None:
        if not isinstance(anfis, ANFIS):
            anfis = ANFIS.load(anfis)
        if anfis.n_inputs != 2:
            raise ControllerConfigError(
                f"ANFIS-MPC needs a 2-input ANFIS (dl, dphi); this one has {anfis.n_inputs} inputs"
            )
        q_min, q_max = WEIGHT_RATIO_Q_RANGE
        valid = f"q_range must be a pair (low, high) with {q_min:g} <= low <= high <= {q_max:g}, got {q_range!r}"
        try:
            lo, hi = (float(v) for v in q_range)
        except (TypeError, ValueError):
            raise ControllerConfigError(valid) from None
        if not (math.isfinite(lo) and math.isfinite(hi) and q_min <= lo <= hi <= q_max):
            raise ControllerConfigError(valid)
        self.anfis = anfis
        self.q_range = (lo, hi)
        bounds = anfis.metadata.get("input_range")
        try:
            self.input_range = None if bounds is None else check_input_range(bounds, 2)
        except ControllerConfigError as exc:
            raise ControllerConfigError(f"ANFIS metadata {exc} ([[dl_lo, dl_hi], [dphi_lo, dphi_hi]])") from None
        base = config if config is not None else MPCConfig()
        # Start the MPC at the middle of the range; every step overrides it.
        self.config = replace(base, weight_ratio_q=0.5 * (lo + hi))
        self.mpc = MPCController(wheel_to_body, self.config)
        self._ref: np.ndarray | None = None

    @property
    def control_period_s(self) -> float:
        """Control period T the controller was built for [s]."""
        return self.config.control_period_s

    def reset(self, reference_poses: ArrayLike) -> None:
        """Start along a reference sampled at the control period (see :meth:`MPCController.reset`)."""
        self.mpc.reset(reference_poses)
        self._ref = np.asarray(reference_poses, dtype=float)

    def weight_for(self, pose: ArrayLike, k: int) -> tuple[float, float, float, float]:
        """``(q, q_raw, dl, dphi)`` the controller would use at step ``k`` from ``pose``."""
        if self._ref is None:
            raise ControllerError("step() called before reset(reference_poses)")
        if not 0 <= k < self._ref.shape[0]:
            raise ControllerError(f"step index k={k} outside the reference (valid 0..{self._ref.shape[0] - 1})")
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ControllerError(f"pose must be 3 finite numbers [x, y, phi], got {pose!r}")
        dl, dphi = paper_errors(pose, self._ref[k])
        x = np.array([dl, dphi])
        if self.input_range is not None:
            x = np.clip(x, self.input_range[:, 0], self.input_range[:, 1])
        q_raw = float(self.anfis.predict(x))
        if not math.isfinite(q_raw):  # cannot happen for a valid ANFIS; never hand NaN to the MPC
            q_raw = self.config.weight_ratio_q
        return float(np.clip(q_raw, *self.q_range)), q_raw, dl, dphi

    def step(self, k: int, pose: ArrayLike) -> ANFISMPCStep:
        """One control period: q from the ANFIS at the measured errors, then the MPC's step with it."""
        t0 = time.perf_counter()
        q, q_raw, dl, dphi = self.weight_for(pose, k)
        t_anfis = time.perf_counter() - t0
        s = self.mpc.step(k, pose, q=q)
        return ANFISMPCStep(
            u=s.u,
            q=q,
            q_raw=q_raw,
            dl=dl,
            dphi=dphi,
            ok=s.ok,
            status=s.status,
            iterations=s.iterations,
            solve_time_s=s.solve_time_s,
            predicted_poses=s.predicted_poses,
            anfis_time_s=t_anfis,
            mpc=s,
        )

    def snapshot(self) -> MPCSnapshot:
        """The MPC's state (see :meth:`MPCController.snapshot`)."""
        return self.mpc.snapshot()

    def restore(self, state: MPCSnapshot) -> None:
        """Return to a state taken by :meth:`snapshot` (see :meth:`MPCController.restore`)."""
        self.mpc.restore(state)
