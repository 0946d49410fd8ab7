"""The paper's MPC (Sec. 3.1, Eqs. 9-23) as a reusable path-tracking controller.

The model ``zeta_dot = R(phi)^T M u`` is linearised along the reference at the chord input ``u_r`` (Eq. 10,
:func:`controllers.se2.chord_twists`, so perfect tracking is a fixed point), discretised (Eq. 11) and condensed over
N_p steps with N_c free increments of ``u_hat = u - u_r`` (Eqs. 12-16). Cost (Eq. 17):
``sum_i e_i^T diag(q, q, 1) e_i + r |dU|^2 + rho eps^2``; wheel-speed (Eq. 18) and rate limits (Eq. 20) are hard,
the slack eps relaxes ``|e_x,i|, |e_y,i| <= eps + c`` (c makes the QP feasible by construction). OSQP is set up
once and only updated by values. ``docs/mpc.md`` derives it equation by equation and shows how the defaults were
chosen.
"""

from controllers.mpc.config import REFERENCE_SELECTIONS, MPCConfig
from controllers.mpc.controller import MPCController, MPCStep

__all__ = ["MPCConfig", "MPCController", "MPCStep", "REFERENCE_SELECTIONS"]
