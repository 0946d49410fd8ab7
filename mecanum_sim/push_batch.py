"""Planning the pushes of B worlds together (:func:`plan_pushes`), bit for bit :func:`~mecanum_sim.push.plan_push` of each.

:func:`~mecanum_sim.push.plan_push` of one world runs, on a scratch copy of
its state with the wheel commands held, the unpushed run and then the guided
push (a PID :class:`~mecanum_sim.push.Guide` against the unpushed run),
re-aimed up to 3 times; with the guide's math and ``_planar`` in Python at
every physics step. :func:`plan_pushes` plans B worlds at once:

* **the unpushed runs**: open loop with the commands held, so each is a
  ``mujoco.rollout`` on the world's own scratch data (on ``nthread`` threads:
  a rollout releases the GIL). Not one rollout call over all B worlds: its
  mjSTATE_FULLPHYSICS states leave out ``qacc_warmstart``, and the live push
  handed over at the end of the period (:func:`plan_and_hold`) needs the
  unpushed run's full integration state there, which a rollout on the world's
  own data leaves in that data (the run is split in two segments there). Each
  rollout starts from the world's state, warmstart (``initial_warmstart``) and
  user inputs (the chassis' ``xfrc_applied`` zeroed, as in ``plan_push``), so
  it is ``plan_push``'s scratch run bit for bit. A rollout stops at the first
  MuJoCo warning; a world whose unpushed run warns is planned by
  ``plan_push`` alone instead;
* **the guided runs**: all worlds in lockstep, one physics step at a time:
  the planar states of all B worlds and the guide's wrenches for all B are
  computed at once with numpy (:class:`GuideBatch`), then each world takes
  its physics step on its own scratch ``MjData`` (``mj_step``, which holds the
  GIL in these bindings: the pulses run on the calling thread). After the
  pulse the settles of all worlds (no wrench) are one rollout call over fresh
  scratch data (``nthread`` threads). Each world re-aims on its own and leaves the lockstep when it is done;
  a world that fails gets its own :class:`~mecanum_sim.errors.ConfigError`,
  the others go on.

A single world to plan (without a hand-over) takes ``plan_push`` itself: for
one world the scalar code is the cheaper.

**Bitwise.** Each world's plan (guide, predicted offset, wrenches, tilt, every
field of its :class:`~mecanum_sim.disturbance.PushReport` but ``cpu_time_s``,
here the batch's CPU time shared equally) is ``plan_push``'s of that world
alone, bit for bit (``tests/test_push_batch.py`` asserts exact equality):
the numpy expressions are the scalar ones elementwise, in the same order;
what numpy would round differently from the scalar code is kept per world in
C (``mju_quat2Mat``) or ``math`` (``atan2``, ``hypot``, ``acos`` mapped over
the batch: numpy's SIMD versions of these differ in the last bit on AVX-512),
and the 3-vector products use the stacked ``np.matmul``, which takes numpy's
own dot/gemv per row as the 1-D ``@`` of the single-world code does.

**Cost.** The physics (600 steps per push at the default 0.3 s pulse and
0.3 s settle) is the same as ``plan_push``'s; what the batch saves is the
Python of the unpushed runs and settles and most of the per-step Python of the
pulses, and it runs physics on threads where cores are free
(``benchmarks/bench_batch.py`` measures it).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from mecanum_sim.disturbance import Disturbance, PushReport, jump_report
from mecanum_sim.errors import ConfigError
from mecanum_sim.push import (
    _MAX_REAIMS,
    _MIN_JERK_PEAK_ACC,
    _BANDWIDTH_DT,
    HOLD_FRACTION,
    MAX_FORCE_G,
    MAX_TILT_RAD,
    Guide,
    LivePush,
    _refuse,
    _report,
    _Scratch,
    min_jerk,
    plan_push,
)

__all__ = ["plan_pushes", "plan_and_hold", "Held", "GuideBatch", "planar_batch", "rollout_engine"]

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: The user inputs a rollout takes as controls (ctrl, applied forces, ...): all, else it clears them.
_USER = int(mujoco.mjtState.mjSTATE_USER)
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
_LOCAL = threading.local()


def planar_batch(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``push._planar`` of K free joints at once, bit for bit.

    Args:
        qpos: The free joints' positions (x, y, z, quaternion), shape (K, 7).
        qvel: Their velocities (linear, body-frame angular), shape (K, 6).

    Returns:
        (x, y, yaw, vx, vy, yaw rate) per joint, shape (K, 6); the rotation matrices, shape (K, 3, 3).
    """
    k = qpos.shape[0]
    rot = np.empty((k, 9))
    for row, quat in zip(rot, qpos[:, 3:7]):
        mujoco.mju_quat2Mat(row, quat)
    rot = rot.reshape(k, 3, 3)
    omega_z = np.matmul(rot[:, 2:3, :], qvel[:, 3:6, None])[:, 0, 0]
    yaw = np.fromiter(map(math.atan2, rot[:, 1, 0], rot[:, 0, 0]), float, k)
    out = np.empty((k, 6))
    out[:, :2] = qpos[:, :2]
    out[:, 2] = yaw
    out[:, 3:5] = qvel[:, :2]
    out[:, 5] = omega_z
    return out, rot


def _tilt_batch(qpos: np.ndarray) -> np.ndarray:
    """``push._tilt`` of K free joints (positions shape (K, 7)) [rad]."""
    qx, qy = qpos[:, 4], qpos[:, 5]
    c = np.clip(1.0 - 2.0 * (qx * qx + qy * qy), -1.0, 1.0)
    return np.fromiter(map(math.acos, c), float, qpos.shape[0])


class GuideBatch:
    """K :class:`~mecanum_sim.push.Guide` s as arrays: :meth:`wrench` of all at once, bit for bit each guide's."""

    def __init__(self, guides: Sequence[Guide]):
        self.guides = list(guides)
        g = self.guides
        self.offset = np.array([x.offset for x in g], dtype=float).reshape(-1, 2)
        self.arm_body = np.array([x.arm_body for x in g], dtype=float).reshape(-1, 3)
        self.mass = np.array([x.mass for x in g])
        self.yaw_inertia = np.array([x.yaw_inertia for x in g])
        self.dt = np.array([x.dt for x in g])
        self.f_max = np.array([x.f_max for x in g])
        self.n = np.array([x.n for x in g], dtype=int)
        self.pure = np.array([x.pure for x in g], dtype=bool)
        gains = []
        for x in g:  # the scalar expressions of Guide.wrench
            wn = _BANDWIDTH_DT / x.dt
            gains.append((3.0 * wn * wn, 3.0 * wn, wn**3))
        self.kp, self.kd, self.ki = (np.array(c) for c in zip(*gains)) if g else (np.empty(0),) * 3
        self._paths = [(x.dt, x.move_s) for x in g]
        self._cache: tuple | None = None

    def wrench(self, i: int, idx: np.ndarray, state: np.ndarray, base: np.ndarray, integral: np.ndarray, rot: np.ndarray):
        """Wrenches of guides ``idx`` for pulse step ``i``: ``Guide.wrench`` of each.

        Args:
            i: Pulse step.
            idx: Which guides, shape (K,).
            state, base: Planar states pushed/unpushed, shape (K, 6).
            integral: The guides' integrator states, shape (K, 3).
            rot: The pushed chassis' rotation matrices, shape (K, 3, 3).

        Returns:
            The wrenches, shape (K, 6); the next integrator states, shape (K, 3).
        """
        k = len(idx)
        offset, dt, mass, kp, kd, ki, f_max, arm_body, pure, yaw_inertia, paths = self._subset(idx)
        sva = np.empty((k, 3))
        for (pdt, move_s), rows in paths:
            s, v, _ = min_jerk(i * pdt, move_s)
            sva[rows] = (s, v, min_jerk((i + 0.5) * pdt, move_s)[2])
        s, v, a_mid = sva[:, :1], sva[:, 1:2], sva[:, 2:3]
        rel = state - base
        rel[:, 2] = (rel[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
        e, ev = rel[:, :2] - s * offset, rel[:, 3:5] - v * offset
        force = mass * (a_mid * offset - kp * e - kd * ev - ki * integral[:, :2])
        norm = np.fromiter(map(math.hypot, force[:, 0], force[:, 1]), float, k)
        capped = norm > f_max
        nxt = integral.copy()
        if capped.any():
            force[capped] *= (f_max[capped] / norm[capped])[:, None]
            free = ~capped
            nxt[free, :2] += e[free] * dt[free]
        else:
            nxt[:, :2] += e * dt
        arm = np.matmul(rot, arm_body)[:, :, 0]
        out = np.empty((k, 6))
        out[:, :2] = force
        out[:, 2] = 0.0
        out[:, 3] = -arm[:, 2] * force[:, 1]
        out[:, 4] = arm[:, 2] * force[:, 0]
        out[:, 5] = arm[:, 0] * force[:, 1] - arm[:, 1] * force[:, 0]
        if pure is not None:
            p = pure
            out[p, 5] -= yaw_inertia * (kp[p, 0] * rel[p, 2] + kd[p, 0] * rel[p, 5] + ki[p, 0] * integral[p, 2])
            nxt[p, 2] += rel[p, 2] * dt[p, 0]
        return out, nxt

    def _subset(self, idx: np.ndarray) -> tuple:
        """The parameters of guides ``idx`` as columns, and its rows per min-jerk path (cached: the subset rarely changes)."""
        key = idx.tobytes()
        if self._cache is None or self._cache[0] != key:
            paths: dict[tuple[float, float], list[int]] = {}
            for row, j in enumerate(idx):
                paths.setdefault(self._paths[j], []).append(row)
            pure = np.nonzero(self.pure[idx])[0]
            self._cache = (key, (
                self.offset[idx], self.dt[idx, None], self.mass[idx, None], self.kp[idx, None], self.kd[idx, None],
                self.ki[idx, None], self.f_max[idx], self.arm_body[idx, :, None], pure if len(pure) else None,
                self.yaw_inertia[idx[pure]], [(path, np.array(rows)) for path, rows in paths.items()],
            ))
        return self._cache[1]


@dataclass
class _World:
    """One world being planned: its scratch simulation, request, current guide and runs."""

    b: int
    scratch: _Scratch
    dist: Disturbance
    guide: Guide
    n_total: int
    largest: float
    base: np.ndarray | None = None
    attempt: int = 0
    held: int = 0
    shadow: np.ndarray | None = None


def plan_pushes(
    models: mujoco.MjModel | Sequence[mujoco.MjModel],
    datas: Sequence[mujoco.MjData],
    body: int,
    qposadr: int,
    disturbances: Sequence[Disturbance],
    *,
    nthread: int = 1,
) -> list[PushReport | ConfigError]:
    """Plan one push per world from the current state of each ``datas[b]`` (all left untouched).

    Args:
        models: The compiled model of each world (or one for all); they must have the same sizes.
        datas: The state of each world at the physics step where its push starts.
        body: Id of the chassis body (the one with the free joint), the same in every world.
        qposadr: Address of the chassis' free joint in ``qpos``.
        disturbances: What to realise in each world.
        nthread: Threads of the unpushed runs and of the settles after the pulses (1: the calling thread; the pulses run on it).

    Returns:
        Per world, what :func:`~mecanum_sim.push.plan_push` of that world alone
        returns (the same report bit for bit but ``cpu_time_s``), or the
        :class:`~mecanum_sim.errors.ConfigError` it would raise.
    """
    return [r for r, _ in plan_and_hold(models, datas, body, qposadr, disturbances, None, nthread=nthread)]


@dataclass(frozen=True)
class Held:
    """A pulse's first ``steps`` physics steps, applied by the caller with the commands held, and what follows.

    Attributes:
        steps: Pulse steps to apply as ``report.wrench(i)``, i < steps (the commands held).
        live: The live push after them (bitwise :meth:`~mecanum_sim.push.LivePush.advance`
            stepped ``steps`` times), None if the pulse ends there.
    """

    steps: int
    live: LivePush | None


def plan_and_hold(
    models, datas, body: int, qposadr: int, disturbances, held: Sequence[int] | None, *, nthread: int = 1
) -> list[tuple[PushReport | ConfigError, Held | None]]:
    """:func:`plan_pushes`, and per world how to apply its pulse's first ``held[b]`` steps without a live push.

    With the commands held the live push applies the plan's wrenches
    (:mod:`mecanum_sim.push`), so a caller that holds them for ``held[b]``
    physics steps can apply ``report.wrench(i)`` itself (e.g. in one rollout)
    and continue from the returned :class:`~mecanum_sim.push.LivePush`:
    bitwise the live push stepped that far (its shadow, the unpushed run's
    integration state there, comes from the plan's unpushed run, run in two
    segments; its integrator from the plan's final guided run).

    Args:
        held: Per world, physics steps the caller holds the commands for from
            the push's start (None: none).

    Returns:
        Per world (report or error, :class:`Held`); no ``Held`` (None) for
        jumps, errors, ``held[b]`` 0, a chassis wrench already applied at the
        start, or a world whose unpushed run warns (planned by ``plan_push``
        alone): apply those pulses with :func:`~mecanum_sim.push.start_push`.
    """
    datas = list(datas)
    disturbances = list(disturbances)
    models = [models] * len(datas) if isinstance(models, mujoco.MjModel) else list(models)
    held = [0] * len(datas) if held is None else [int(h) for h in held]
    if not (len(models) == len(datas) == len(disturbances) == len(held)):
        raise ConfigError(f"plan_pushes needs one model, data and disturbance per world, got {len(models)}, {len(datas)}, {len(disturbances)}.")
    cpu0 = time.process_time()
    results: list = [None] * len(datas)
    lives: list[Held | None] = [None] * len(datas)
    worlds: list[_World] = []
    for b, (model, data, dist) in enumerate(zip(models, datas, disturbances)):
        if dist.mode == "jump":
            results[b] = jump_report(dist, model.opt.timestep)
            continue
        try:
            worlds.append(_setup(b, model, data, body, qposadr, dist))
        except ConfigError as exc:
            results[b] = exc
            continue
        # a chassis wrench at the start would be in the live push's shadow, not in the plan's unpushed run
        clean = not data.xfrc_applied[body].any()
        worlds[-1].held = min(held[b], worlds[-1].guide.n) if clean and held[b] > 0 else 0
    if len(worlds) == 1 and not worlds[0].held:  # one world: the scalar path is the cheaper
        w = worlds[0]
        try:
            results[w.b] = plan_push(models[w.b], datas[w.b], body, qposadr, w.dist)
        except ConfigError as exc:
            results[w.b] = exc
        return list(zip(results, lives))
    alone = []
    _base_runs(worlds, nthread)
    for w in worlds:
        if w.base is None:
            alone.append(w)
        elif not np.all(np.isfinite(w.base)):
            results[w.b] = _refuse(w.dist, "the physics faults without the push", w.largest)
            w.base = None
    done = _guided_lockstep([w for w in worlds if w.base is not None], nthread)
    share = (time.process_time() - cpu0) / max(1, len(worlds) - len(alone))
    for w, outcome in done:
        if isinstance(outcome, ConfigError):
            results[w.b] = outcome
            continue
        rel, wrenches, tilt, integrals = outcome
        results[w.b] = _report(w.dist, w.guide, rel, wrenches, tilt, share)
        if w.held:
            live = LivePush(w.guide, w.held, w.shadow, integrals[w.held].copy()) if w.held < w.guide.n else None
            lives[w.b] = Held(w.held, live)
    for w in alone:  # its unpushed run warns: plan_push's own path, which steps on through the warning
        try:
            results[w.b] = plan_push(models[w.b], datas[w.b], body, qposadr, w.dist)
        except ConfigError as exc:
            results[w.b] = exc
    return list(zip(results, lives))


def _setup(b: int, model, data, body: int, qposadr: int, dist: Disturbance) -> _World:
    """plan_push up to the unpushed run: the scratch copy, the bound check and the first guide."""
    scratch = _Scratch(model, data, body, qposadr)
    dt = model.opt.timestep
    n = max(1, int(round(dist.pulse_s / dt)))
    f_max = MAX_FORCE_G * scratch.mass * float(np.linalg.norm(model.opt.gravity) or 9.81)
    move_s = (1.0 - HOLD_FRACTION) * n * dt
    largest = f_max * move_s**2 / (_MIN_JERK_PEAK_ACC * scratch.mass)
    if dist.displacement_m > largest:
        raise _refuse(dist, f"its path alone needs more than the force bound {f_max:.0f} N", largest)
    guide = Guide(
        scratch.qa, scratch.va, scratch.mass, scratch.yaw_inertia, scratch.arm_body, dist.offset,
        n, dt, move_s, f_max, bool(dist.pure_translation),
    )
    return _World(b, scratch, dist, guide, n + int(round(dist.settle_s / dt)), largest)


def rollout_engine(nthread: int = 1):
    """This thread's ``mujoco.rollout.Rollout`` with ``nthread`` threads of its own (1: it runs on the calling thread).

    Kept per thread and thread count: a Rollout object must not be shared by
    threads, and building one (with its pool) costs more than a short rollout.
    """
    engines = getattr(_LOCAL, "engines", None)
    if engines is None:
        engines = _LOCAL.engines = {}
    if nthread not in engines:
        import mujoco.rollout  # here, not at import (as in the batched backend)

        engines[nthread] = mujoco.rollout.Rollout(nthread=0 if nthread <= 1 else nthread)
    return engines[nthread]


def _rollout(models, datas, nsteps: list[int], nthread: int) -> list[tuple[np.ndarray, np.ndarray] | None]:
    """Each ``datas[k]`` run on open loop for ``nsteps[k]`` steps with its inputs held, all in one ``mujoco.rollout``.

    The datas are left untouched (the rollout runs on fresh scratch data,
    from each one's FULLPHYSICS state, warmstart and user inputs). Returns per world (qpos, qvel) at the start and after
    each step, shapes (nsteps + 1, nq) and (nsteps + 1, nv), or None where
    the run warned (the rollout stops there: its clock stops in the states;
    one step more than asked shows a warning in the last step too).
    """
    m0 = models[0]
    nstep = max(nsteps) + 1
    nstate, nin, nq, nv = mujoco.mj_stateSize(m0, _FULL), mujoco.mj_stateSize(m0, _USER), m0.nq, m0.nv
    states = np.empty((len(datas), nstep + 1, nstate))
    warm = np.empty((len(datas), nv))
    control = np.empty((len(datas), nstep, nin))
    for k, (m, d) in enumerate(zip(models, datas)):
        mujoco.mj_getState(m, d, states[k, 0], _FULL)
        warm[k] = d.qacc_warmstart
        mujoco.mj_getState(m, d, control[k, 0], _USER)
    control[:, 1:] = control[:, :1]
    nthread = max(1, min(nthread, len(datas)))
    scratch = [mujoco.MjData(m0) for _ in range(nthread)]  # fresh: xfrc_applied zero
    out = np.empty((len(datas), nstep, nstate))
    rollout_engine(nthread).rollout(
        list(models), scratch, np.ascontiguousarray(states[:, 0]), control, control_spec=_USER, skip_checks=True,
        nstep=nstep, initial_warmstart=warm, state=out, sensordata=None, chunk_size=None,
    )
    states[:, 1:] = out
    runs: list[tuple[np.ndarray, np.ndarray] | None] = []
    for k, n in enumerate(nsteps):
        if not np.all(np.diff(states[k, : n + 2, 0]) > 0):
            runs.append(None)
        else:
            runs.append((states[k, : n + 1, 1 : 1 + nq], states[k, : n + 1, 1 + nq : 1 + nq + nv]))
    return runs


def _base_runs(worlds: list[_World], nthread: int) -> None:
    """The unpushed runs: sets each world's ``base`` (planar states, (n_total + 1, 6); None where the run warned) and ``shadow``.

    Each runs on the world's own scratch data as ``mujoco.rollout`` s (the GIL
    released; on ``nthread`` threads), in two segments when the world hands a
    live push over after ``held`` steps: the unpushed run's integration state
    there (warmstart included, which a rollout's states leave out) is the live
    push's shadow.
    """
    groups = min(nthread, len(worlds))
    if groups <= 1:
        for w in worlds:
            _base_run(w)
        return
    with ThreadPoolExecutor(groups, thread_name_prefix="push-batch") as pool:  # starting threads is cheap next to a plan (~20 ms)
        for f in [pool.submit(_base_run, w) for w in worlds]:
            f.result()


def _base_run(w: _World) -> None:
    m, d = w.scratch.model, w.scratch.data
    qa, va = w.scratch.qa, w.scratch.va
    engine = rollout_engine(1)
    nstate, nin = mujoco.mj_stateSize(m, _FULL), mujoco.mj_stateSize(m, _USER)
    states = np.empty((w.n_total + 1, nstate))
    mujoco.mj_getState(m, d, states[0], _FULL)
    control = np.empty((1, 1, nin))
    d.xfrc_applied[w.scratch.body] = 0.0  # as _Scratch.run without a guide (the other bodies' keep the start's)
    mujoco.mj_getState(m, d, control[0, 0], _USER)
    done = 0
    for seg in ([w.held, w.n_total - w.held] if 0 < w.held < w.guide.n else [w.n_total]):
        state0 = states[done : done + 1].copy()
        warm = d.qacc_warmstart.copy()[None]
        engine.rollout(
            [m], [d], state0, np.broadcast_to(control, (1, seg, nin)).copy(), control_spec=_USER, skip_checks=True,
            nstep=seg, initial_warmstart=warm, state=states[None, done + 1 : done + 1 + seg], sensordata=None, chunk_size=None,
        )
        if d.warning.number.any():  # it warned (the rollout stopped there): plan_push's own path
            w.base = None
            d.warning.number[:] = 0
            return
        done += seg
        if done == w.held < w.guide.n:
            w.shadow = np.empty(mujoco.mj_stateSize(m, _STATE_SPEC))
            mujoco.mj_getState(m, d, w.shadow, _STATE_SPEC)
    w.base = planar_batch(states[:, 1 + qa : 1 + qa + 7], states[:, 1 + m.nq + va : 1 + m.nq + va + 6])[0]


def _guided_lockstep(worlds: list[_World], nthread: int) -> list[tuple[_World, object]]:
    """``push._guided`` of every world, in lockstep; per world its ConfigError or (rel, wrenches, tilt)."""
    done: list[tuple[_World, object]] = []
    active = list(worlds)
    while active:
        pushed, wrenches, tilt, integrals = _run_guided(active, nthread)
        still = []
        for k, w in enumerate(active):
            outcome = _judge(w, pushed[k, : w.n_total + 1], wrenches[k, : w.guide.n], float(tilt[k]), integrals[k])
            if outcome is None:
                still.append(w)
            else:
                done.append((w, outcome))
        active = still
    return done


def _judge(w: _World, pushed: np.ndarray, wrenches: np.ndarray, tilt: float, integrals: np.ndarray):
    """One guided run of ``w`` judged as ``push._guided`` does: None to run again (re-aimed), else the outcome."""
    dist, guide = w.dist, w.guide
    fault = w.scratch.fault()
    if fault is not None or not np.all(np.isfinite(pushed)):
        return _refuse(dist, f"the physics faults during the push ({fault or 'non-finite state'})", w.largest)
    if tilt > MAX_TILT_RAD:
        why = f"it tilts the chassis by {np.degrees(tilt):.1f} deg (limit {np.degrees(MAX_TILT_RAD):.0f} deg)"
        return _refuse(dist, why, dist.displacement_m * MAX_TILT_RAD / tilt)
    rel = pushed - w.base
    rel[:, 2] = (rel[:, 2] + np.pi) % (2.0 * np.pi) - np.pi
    miss = dist.offset - rel[guide.n, :2]
    if not (np.linalg.norm(miss) <= 0.25 * dist.tolerance * dist.displacement_m or w.attempt == _MAX_REAIMS):
        w.guide = replace(guide, offset=guide.offset + miss)
        w.attempt += 1
        return None
    if np.linalg.norm(miss) > dist.tolerance * dist.displacement_m:
        why = f"the guided push ends {np.linalg.norm(miss):.3g} m from the requested offset (tolerance {dist.tolerance:g})"
        return _refuse(dist, why, w.largest)
    return rel, wrenches, tilt, integrals


def _run_guided(worlds: list[_World], nthread: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_Scratch.run`` with each world's guide: the pulses in lockstep, then the settles in one rollout.

    Returns:
        The planar states, shape (K, steps + 1, 6) (world k's first n_total + 1 rows valid);
        the wrenches, shape (K, pulse steps, 6); the largest tilts, shape (K,);
        the integrators after each pulse step, shape (K, pulse steps + 1, 3).
    """
    k_all = len(worlds)
    n_total = np.array([w.n_total for w in worlds])
    n_pulse = np.array([w.guide.n for w in worlds])
    guides = GuideBatch([w.guide for w in worlds])
    qa, va, body = worlds[0].scratch.qa, worlds[0].scratch.va, worlds[0].scratch.body
    for w in worlds:
        w.scratch.reset()
    models = [w.scratch.model for w in worlds]
    datas = [w.scratch.data for w in worlds]
    xfrc = [d.xfrc_applied[body] for d in datas]
    pushed = np.full((k_all, int(n_total.max()) + 1, 6), np.nan)
    wrenches = np.zeros((k_all, int(n_pulse.max()), 6))
    tilt = np.zeros(k_all)
    integral = np.zeros((k_all, 3))
    integrals = np.zeros((k_all, int(n_pulse.max()) + 1, 3))  # the integrator after each pulse step
    base = np.full((k_all, int(n_pulse.max()), 6), np.nan)
    for k, w in enumerate(worlds):
        base[k, : w.guide.n] = w.base[: w.guide.n]
    live = np.arange(k_all)
    qpos, qvel = np.empty((k_all, 7)), np.empty((k_all, 6))
    for i in range(int(n_pulse.max()) + 1):
        if (n_pulse[live] < i).any():
            live = live[n_pulse[live] >= i]
        for j, k in enumerate(live):
            qpos[j], qvel[j] = datas[k].qpos[qa : qa + 7], datas[k].qvel[va : va + 6]
        nl = len(live)
        planar, rot = planar_batch(qpos[:nl], qvel[:nl])
        pushed[live, i] = planar
        if i > 0:
            tilt[live] = np.fmax(tilt[live], _tilt_batch(qpos[:nl]))  # the tilt after step i - 1
        guided = n_pulse[live] > i
        if not guided.any():
            break
        g = live if guided.all() else live[guided]
        w, integral[g] = guides.wrench(i, g, planar[guided], base[g, i], integral[g], rot[guided])
        wrenches[g, i] = w
        integrals[g, i + 1] = integral[g]
        for k, row in zip(g, w):
            xfrc[k][:] = row
            mujoco.mj_step(models[k], datas[k])
    for x in xfrc:
        x[:] = 0.0
    settling = [k for k in range(k_all) if n_total[k] > n_pulse[k]]
    if settling:
        _settle(worlds, settling, pushed, tilt, nthread)
    return pushed, wrenches, tilt, integrals


def _settle(worlds: list[_World], settling: list[int], pushed: np.ndarray, tilt: np.ndarray, nthread: int) -> None:
    """The steps after the pulse (no wrench) of worlds ``settling``, from their scratch data, in one rollout.

    Fills ``pushed[k, n + 1 : n_total + 1]`` and raises ``tilt[k]`` by those
    steps. A world whose settle warns (the rollout stops there) steps on its
    own scratch data instead, as ``_Scratch.run`` does.
    """
    runs = _rollout([worlds[k].scratch.model for k in settling], [worlds[k].scratch.data for k in settling],
                    [worlds[k].n_total - worlds[k].guide.n for k in settling], nthread)
    qa, va = worlds[0].scratch.qa, worlds[0].scratch.va
    for k, run in zip(settling, runs):
        w = worlds[k]
        n, n_total = w.guide.n, w.n_total
        if run is None:  # step on, one step at a time
            m, d = w.scratch.model, w.scratch.data
            q = np.empty((n_total - n, 7))
            v = np.empty((n_total - n, 6))
            for j in range(n_total - n):
                mujoco.mj_step(m, d)
                q[j], v[j] = d.qpos[qa : qa + 7], d.qvel[va : va + 6]
        else:
            q, v = run[0][1:, qa : qa + 7], run[1][1:, va : va + 6]
        pushed[k, n + 1 : n_total + 1] = planar_batch(q, v)[0]
        tilt[k] = max(tilt[k], float(np.fmax.reduce(_tilt_batch(q))))
