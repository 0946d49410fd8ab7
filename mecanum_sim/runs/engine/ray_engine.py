"""The Ray engine: jobs as Ray tasks, on a local Ray instance or an existing cluster.

``address=None`` starts a private local instance with ``workers`` CPUs;
``"auto"`` joins the cluster this machine belongs to, ``HOST:PORT`` (or
``ray://HOST:PORT`` for Ray Client) a given one, so one flag scales a sweep
past one machine. Each task takes one CPU and runs :func:`~mecanum_sim.runs.engine.worker.execute`
with one BLAS thread, exactly as a local-pool worker does, so both engines
give bit-identical results. Ray reuses its worker processes, so the
per-process model cache persists across tasks. Starting Ray costs seconds
(measured 5-6 s for ``ray.init`` plus warm-up on 2 cores); it is paid once per
engine and reported as :attr:`~mecanum_sim.runs.engine.base.Engine.start_cost_s`.
Ray is an optional dependency: ``pip install 'mecanum-sim[ray]'``.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Iterator

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.engine.base import Engine, mark_job
from mecanum_sim.runs.engine.worker import BLAS_ENV, Outcome, execute, warm_up

__all__ = ["RayEngine", "check_address"]

_ADDRESS = re.compile(r"^(ray://)?(\[[0-9A-Fa-f:]+\]|[A-Za-z0-9.-]+):\d{1,5}$")


def check_address(address: str | None) -> str | None:
    """``address`` validated: None (start Ray locally), ``"auto"``, ``HOST:PORT`` or ``ray://HOST:PORT``."""
    if address is None or address == "auto" or (isinstance(address, str) and _ADDRESS.match(address)):
        return address
    raise ConfigError(
        f"Ray address must be 'auto' (the cluster this machine is in) or HOST:PORT (ray://HOST:PORT for Ray Client), got {address!r}"
    )


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray engine needs Ray: pip install 'mecanum-sim[ray]'") from None
    return ray


class RayEngine(Engine):
    """Ray tasks, one CPU each.

    Args:
        workers: CPUs of the local instance started when ``address`` is None
            (None: one per core); ignored when joining a cluster, whose CPUs
            are used instead [-].
        address: None, ``"auto"``, ``HOST:PORT`` or ``ray://HOST:PORT``.

    Raises:
        ConfigError: Ray is not installed, or the address is malformed.
    """

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None):
        super().__init__(workers)
        self.address = check_address(address)
        self._ray = _import_ray()
        self._connected = False  # this engine called ray.init (and so calls ray.shutdown)
        self._execute = None

    def _start(self) -> None:
        ray = self._ray
        if not ray.is_initialized():
            common = dict(runtime_env={"env_vars": dict(BLAS_ENV)}, logging_level=logging.WARNING)
            if self.address is None:
                # "local": a private instance even if another one runs on this machine.
                ray.init(address="local", num_cpus=self.workers, include_dashboard=False, **common)
            else:
                ray.init(address=self.address, **common)
            self._connected = True
        if self.address is not None:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._execute = ray.remote(num_cpus=1, max_retries=0)(execute)
        warm = ray.remote(num_cpus=1)(warm_up)
        ray.get([warm.remote() for _ in range(self.workers)])

    def _run(self, fn: Callable, jobs: list, want_versions: bool) -> Iterator[tuple[int, Outcome]]:
        ray = self._ray
        self.start()
        refs = [self._execute.remote(fn, job, want_versions) for job in jobs]
        position = {ref: k for k, ref in enumerate(refs)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        outcome = ray.get(ref)
                    except Exception as exc:  # Ray re-raises the task's exception (an instance of its class)
                        raise mark_job(exc, position[ref]) from None
                    yield position[ref], outcome
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        """Disconnect if this engine connected: a local instance it started stops, a joined cluster keeps running."""
        if self._connected and self._ray.is_initialized():
            self._ray.shutdown()
        self._connected = False
        super().close()
