"""Streaming a recording to a Rerun viewer: connect to a running one, or serve one (gRPC and web viewer).

Rerun's own sinks do the work (``GrpcSink`` connects to a viewer's or a
server's gRPC proxy, ``GrpcServerSink`` hosts one, ``serve_web_viewer`` serves
the browser viewer bundled with rerun-sdk). A :class:`LiveViewer` is opened
before a rollout, so that a bad address or a port in use fails before any
work, and a viewer can be started or connected while the rollout runs; the
:class:`~mecanum_sim.io.recording.Recorder` sends it the recording when the
rollout ends. Used by ``mecanum-sim rollout --connect [URL]`` and ``--serve [PORT]``;
rerun is imported only when a viewer is opened (the constants serve ``--help``).
"""

from __future__ import annotations

import socket
import uuid
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

from mecanum_sim.errors import RecordingError

if TYPE_CHECKING:
    import rerun as rr

__all__ = ["DEFAULT_CONNECT_URL", "DEFAULT_SERVE_PORT", "DEFAULT_WEB_PORT", "LiveViewer", "viewer_address"]

#: Where a viewer started with plain ``rerun`` listens.
DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
#: gRPC port of ``--serve`` without a value (Rerun's default).
DEFAULT_SERVE_PORT = 9876
#: Port of the web viewer ``--serve`` hosts (Rerun's default).
DEFAULT_WEB_PORT = 9090

_DEFAULT_PORTS = {"rerun+http": 80, "rerun+https": 443, "rerun": 443}
_CONNECT_TIMEOUT_S = 2.0
_FLUSH_TIMEOUT_S = 30.0


def viewer_address(url: str) -> tuple[str, int]:
    """Host and port of a viewer URL ``rerun+http://HOST:PORT/proxy`` (also ``rerun+https://``, ``rerun://``).

    Raises:
        RecordingError: The URL has another scheme or path, or no host.
    """
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = -1
    if parts.scheme not in _DEFAULT_PORTS or parts.path != "/proxy" or not parts.hostname or port == -1:
        raise RecordingError(
            f"viewer URL must look like {DEFAULT_CONNECT_URL} (scheme rerun+http, rerun+https or rerun; path /proxy), got {url!r}"
        )
    return parts.hostname, port if port is not None else _DEFAULT_PORTS[parts.scheme]


def _check_listening(url: str) -> None:
    """Fail at once when nothing accepts connections at ``url`` (Rerun itself would retry, then drop the data)."""
    host, port = viewer_address(url)
    try:
        socket.create_connection((host, port), timeout=_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise RecordingError(
            f"no Rerun viewer is listening at {url} ({exc.strerror or exc}); start one first (`rerun`), or use --serve"
        ) from None


class LiveViewer:
    """One recording streamed to a viewer; see :meth:`connect` and :meth:`serve`.

    Attributes:
        url: The gRPC URL the recording goes to (a viewer connects here with ``rerun --connect URL``).
        web_url: The browser viewer's address when serving one, else None.
        recording_id: The id of the recording (the file written beside it uses the same).
    """

    def __init__(self, stream: rr.RecordingStream, url: str, web_url: str | None, recording_id: str) -> None:
        self._stream: rr.RecordingStream | None = stream
        self.url = url
        self.web_url = web_url
        self.recording_id = recording_id

    @classmethod
    def connect(cls, url: str, application_id: str = "mecanum_sim") -> LiveViewer:
        """Stream to the viewer (or server) listening at ``url``.

        Raises:
            RecordingError: The URL is malformed or nothing listens there.
        """
        import rerun as rr

        _check_listening(url)
        recording_id = str(uuid.uuid4())
        stream = rr.RecordingStream(application_id, recording_id=recording_id)
        stream.set_sinks(rr.GrpcSink(url))
        return cls(stream, url, None, recording_id)

    @classmethod
    def serve(
        cls,
        port: int = DEFAULT_SERVE_PORT,
        web_port: int | None = DEFAULT_WEB_PORT,
        application_id: str = "mecanum_sim",
    ) -> LiveViewer:
        """Host a gRPC server on 127.0.0.1:``port`` (it keeps the data for viewers that connect later) and a web viewer.

        Args:
            port: gRPC port.
            web_port: Port of the web viewer (all interfaces, as Rerun serves it), or None for none.
            application_id: Rerun application id.

        Raises:
            RecordingError: A port is in use or cannot be bound.
        """
        import rerun as rr

        recording_id = str(uuid.uuid4())
        stream = rr.RecordingStream(application_id, recording_id=recording_id)
        try:
            sink = rr.GrpcServerSink(bind_ip="127.0.0.1", port=port)
            stream.set_sinks(sink)
            web_url = None
            if web_port is not None:
                rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=sink.uri)
                web_url = f"http://127.0.0.1:{web_port}/?url={sink.uri}"
        except (RuntimeError, OSError) as exc:
            stream.disconnect()
            raise RecordingError(
                f"cannot serve the recording: {str(exc).splitlines()[0]}; choose other ports (--serve PORT, --web-port PORT)"
            ) from None
        return cls(stream, sink.uri, web_url, recording_id)

    def stream(self) -> rr.RecordingStream:
        """The recording stream to log into.

        Raises:
            RecordingError: The viewer was closed.
        """
        if self._stream is None:
            raise RecordingError(f"the stream to {self.url} is closed")
        return self._stream

    def flush(self) -> None:
        """Send everything logged so far (waits up to 30 s for a slow viewer)."""
        self.stream().flush(timeout_sec=_FLUSH_TIMEOUT_S)

    def close(self) -> None:
        """Flush and disconnect (a served recording is no longer available). Safe to call more than once."""
        if self._stream is not None:
            self._stream.flush(timeout_sec=_FLUSH_TIMEOUT_S)
            self._stream.disconnect()
            self._stream = None
