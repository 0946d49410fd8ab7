"""The Ray engine: jobs as Ray tasks, on a local Ray instance or an existing cluster.

``address=None`` starts a private local instance with ``workers`` CPUs;
``"auto"`` joins the cluster this machine belongs to, ``HOST:PORT`` (or
``ray://HOST:PORT`` for Ray Client) a given one, so one flag scales a sweep
past one machine. Each task takes one CPU and runs :func:`~mecanum_sim.runs.engine.worker.execute`
with one BLAS thread, exactly as a local-pool worker does, so both engines
give bit-identical results. Ray reuses its worker processes, so the
per-process model cache persists across tasks. Starting Ray costs seconds; it
is paid once per engine and reported as
:attr:`~mecanum_sim.runs.engine.base.Engine.start_cost_s`. An address that does
not answer fails within :data:`PROBE_TIMEOUT_S`, and a worker that dies raises
:class:`~mecanum_sim.runs.engine.base.WorkerDied` naming the job.
Ray is an optional dependency: ``pip install 'mecanum-sim[ray]'``.
"""

from __future__ import annotations

import importlib.util
import logging
import re
import socket
from collections.abc import Callable, Iterator

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.engine.base import Engine, WorkerDied, mark_job
from mecanum_sim.runs.engine.worker import BLAS_ENV, Outcome, execute, warm_up

__all__ = ["PROBE_TIMEOUT_S", "RayEngine", "check_address", "probe_address"]

_ADDRESS = re.compile(r"^(ray://)?(\[[0-9A-Fa-f:]+\]|[A-Za-z0-9.-]+):\d{1,5}$")


def check_address(address: str | None) -> str | None:
    """``address`` validated: None (start Ray locally), ``"auto"``, ``HOST:PORT`` or ``ray://HOST:PORT``."""
    if address is None or address == "auto" or (isinstance(address, str) and _ADDRESS.match(address)):
        return address
    raise ConfigError(
        "Ray address must be 'auto' (the cluster this machine is in) or HOST:PORT (ray://HOST:PORT for Ray Client), "
        f"got {address!r}"
    )


#: How long a cluster address may take to accept a TCP connection [s].
PROBE_TIMEOUT_S = 5.0


def probe_address(address: str, timeout_s: float = PROBE_TIMEOUT_S) -> None:
    """Raise :class:`ConfigError` unless something accepts a TCP connection at ``HOST:PORT`` within ``timeout_s``.

    ``ray.init`` keeps retrying an address that does not answer for minutes;
    this fails in seconds instead. ``ray://`` addresses also need Ray Client.
    """
    client = address.startswith("ray://")
    if client and importlib.util.find_spec("grpc") is None:
        raise ConfigError(f"the Ray address {address!r} uses Ray Client, which needs: pip install 'ray[client]'")
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ConfigError(
            f"no Ray cluster answers at {address!r} within {timeout_s:g} s ({exc.strerror or exc}); "
            "start one (`ray start --head`) or give its address, or drop --ray-address to start Ray here"
        ) from None


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray engine needs Ray: pip install 'mecanum-sim[ray]'") from None
    return ray


class _NeverRaised(Exception):
    """Stands in for Ray's worker-death errors where Ray has none."""


def _died_errors() -> tuple[type[BaseException], ...]:
    """Ray's exceptions for a task whose worker or node died."""
    try:
        from ray import exceptions
    except ImportError:
        return ()
    names = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "OutOfMemoryError")
    return tuple(getattr(exceptions, n) for n in names if hasattr(exceptions, n))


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
                if self.address != "auto":
                    probe_address(self.address)
                try:
                    ray.init(address=self.address, **common)
                except (ConnectionError, RuntimeError, ValueError) as exc:
                    raise ConfigError(
                        f"cannot join the Ray cluster at {self.address!r}: {exc}".splitlines()[0]
                    ) from None
            self._connected = True
        if self.address is not None:
            self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._execute = ray.remote(num_cpus=1, max_retries=0)(execute)
        warm = ray.remote(num_cpus=1)(warm_up)
        ray.get([warm.remote() for _ in range(self.workers)])

    def _run(self, fn: Callable, jobs: list, want_versions: bool) -> Iterator[tuple[int, Outcome]]:
        ray, died = self._ray, _died_errors() or (_NeverRaised,)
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
                    except died as exc:
                        raise WorkerDied(f"a Ray worker died ({type(exc).__name__})", position[ref]) from None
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
