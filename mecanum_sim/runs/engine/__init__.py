"""The rollout engine: one interface that every many-rollout command runs on.

``make_engine(name, workers=..., address=...)`` builds an engine from the
:data:`ENGINES` registry (the CLI's ``--engine`` choices); ``engine.map(fn,
jobs, progress=..., store=...)`` returns ``[fn(job) for job in jobs]`` in job
order, run serially, on a local process pool, or on Ray, with a progress bar
and an optional resumable :class:`~mecanum_sim.runs.store.ResultStore`::

    from mecanum_sim.runs.engine import make_engine, rollout_metrics
    from mecanum_sim.runs.store import ResultStore

    with make_engine("local") as engine, ResultStore("runs.jsonl", resume=True) as store:
        metrics = engine.map(rollout_metrics, specs, store=store)

The same jobs give bit-identical results on every engine.
"""

from __future__ import annotations

from collections.abc import Callable

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.engine.base import Completed, Engine, default_workers
from mecanum_sim.runs.engine.jobs import rollout_metrics
from mecanum_sim.runs.engine.local import LocalEngine
from mecanum_sim.runs.engine.ray_engine import RayEngine
from mecanum_sim.runs.engine.serial import SerialEngine

__all__ = [
    "ENGINES",
    "Completed",
    "Engine",
    "LocalEngine",
    "RayEngine",
    "SerialEngine",
    "default_workers",
    "make_engine",
    "rollout_metrics",
]


#: Engine factories by name: ``factory(workers=None, **options) -> Engine``.
ENGINES: dict[str, Callable[..., Engine]] = {
    "local": LocalEngine,
    "ray": RayEngine,  # imports Ray only when built
    "serial": SerialEngine,
}


def make_engine(name: str = "local", *, workers: int | None = None, address: str | None = None) -> Engine:
    """The engine registered as ``name``.

    Args:
        name: A key of :data:`ENGINES`.
        workers: Parallel jobs (None: one per core; ``serial``: 1) [-].
        address: Ray cluster to join (``ray`` only): ``"auto"`` or ``HOST:PORT``.

    Raises:
        ConfigError: Unknown name, bad worker count, an address for an engine
            other than ``ray``, or Ray not installed.
    """
    if name not in ENGINES:
        raise ConfigError(f"unknown engine {name!r}; available: {', '.join(ENGINES)}")
    if address is not None and name != "ray":
        raise ConfigError(
            f"a cluster address applies to the ray engine only (got engine {name!r}, address {address!r})"
        )
    options = {} if address is None else {"address": address}
    return ENGINES[name](workers, **options)
