"""Streaming a recording to a Rerun viewer (``mecanum-sim rollout --connect [URL]`` / ``--serve [PORT]``).

A :class:`LiveViewer` is opened before the rollout, so a bad address or a port in use fails before any work; the
:class:`~mecanum_sim.io.recording.Recorder` sends it the recording at the end. Rerun's own sinks do the work.
"""

from __future__ import annotations

import socket
import uuid
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

from mecanum_sim.errors import RecordingError

if TYPE_CHECKING:
    import rerun as rr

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
    """Host and port of a viewer URL ``rerun+http://HOST:PORT/proxy`` (also ``rerun+https://``, ``rerun://``)."""
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = -1
    if parts.scheme not in _DEFAULT_PORTS or parts.path != "/proxy" or not parts.hostname or port == -1:
        raise RecordingError(
            f"viewer URL must look like {DEFAULT_CONNECT_URL} (scheme rerun+http, rerun+https or rerun; "
            f"path /proxy), got {url!r}"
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
    """One recording streamed to a viewer at the gRPC ``url`` (and the browser viewer's ``web_url`` when serving)."""

    def __init__(self, stream: rr.RecordingStream, url: str, web_url: str | None, recording_id: str) -> None:
        self._stream: rr.RecordingStream | None = stream
        self.url = url
        self.web_url = web_url
        self.recording_id = recording_id

    @classmethod
    def connect(cls, url: str, application_id: str = "mecanum_sim") -> LiveViewer:
        """Stream to the viewer (or server) listening at ``url``; RecordingError if malformed or nothing listens."""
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
        """Host a gRPC server on 127.0.0.1:``port`` (keeping the data for later viewers) and a web viewer on
        ``web_port`` (all interfaces; None for none); RecordingError if a port cannot be bound."""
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
                f"cannot serve the recording: {str(exc).splitlines()[0]}; "
                "choose other ports (--serve PORT, --web-port PORT)"
            ) from None
        return cls(stream, sink.uri, web_url, recording_id)

    def stream(self) -> rr.RecordingStream:
        """The recording stream to log into (RecordingError once closed)."""
        if self._stream is None:
            raise RecordingError(f"the stream to {self.url} is closed")
        return self._stream

    def flush(self) -> None:
        """Send everything logged so far (waits for a slow viewer)."""
        self.stream().flush(timeout_sec=_FLUSH_TIMEOUT_S)

    def close(self) -> None:
        """Flush and disconnect (a served recording is no longer available). Safe to call more than once."""
        if self._stream is not None:
            self._stream.flush(timeout_sec=_FLUSH_TIMEOUT_S)
            self._stream.disconnect()
            self._stream = None
