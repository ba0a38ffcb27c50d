"""Where a Rerun stream goes: an .rrd file, a spawned viewer, a running viewer, or a server.

Each failure that rerun would only log (or report seconds later) is checked up front and raised
as a one-line ReplayError: a missing viewer executable, nothing listening at the connect URL, a
port already taken for serving.

An .rrd file is written by gpdmp, not by rerun's file sink: the stream goes to rerun's
in-memory ``binary_stream`` and ``RrdFile.write`` writes its bytes at the end, so that a full
disk is one OSError naming the file. (Rerun's own writer thread reports a failed write only as
log lines on stderr and "File-writer thread shut down prematurely" at the flush — or its
flush waits for ever when the thread dies during it: measured on a full 16 MiB tmpfs.) The
bytes are held in memory until then: about the size of the file (3 MB for 150 s of one arm
at 1 kHz).
"""

from __future__ import annotations

import shutil
import socket
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote, urlsplit

from gpdmp_cli.errors import ReplayError

if TYPE_CHECKING:  # rerun is imported where a stream is opened: check_sink needs none of it
    import rerun as rr
    import rerun.blueprint as rrb

MODES = ("save", "spawn", "connect", "serve")
DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
GRPC_SCHEMES = ("rerun", "rerun+http", "rerun+https")
WEB_PORT = 9090  # rerun's default web-viewer port
CONNECT_TIMEOUT_S = 2.0


def check_sink(mode: str, path: Path | None, url: str | None = None) -> None:
    """Raise ReplayError for an unknown mode, "save" without a path in an existing folder, an
    invalid URL (connect, serve) or no viewer executable (spawn): everything about the sink
    that can be known before the replay is computed."""
    if mode not in MODES:
        raise ReplayError(f"unknown Rerun mode {mode!r}; use one of {list(MODES)}")
    if mode in ("connect", "serve"):
        grpc_address(url or DEFAULT_URL)
    if mode == "spawn" and viewer_executable() is None:
        raise ReplayError(
            "no `rerun` viewer executable found beside Python or on PATH; install rerun-sdk "
            "in this environment, or save an .rrd file and open it elsewhere"
        )
    if mode == "save" and path is None:
        raise ReplayError("Rerun mode 'save' needs a path to write the .rrd file to")
    if mode == "save" and path is not None and not Path(path).parent.is_dir():
        raise ReplayError(f"cannot write {path}: the folder {Path(path).parent} does not exist")


class RrdFile:
    """The .rrd of a save-mode stream: ``rec``'s data collects in memory until ``write``."""

    def __init__(self, rec: rr.RecordingStream, path: Path, blueprint: rrb.Blueprint) -> None:
        import rerun as rr

        self.path = Path(path)
        self._stream = rr.binary_stream(recording=rec)
        rr.send_blueprint(blueprint, make_active=False, make_default=True, recording=rec)

    def write(self) -> None:
        """Flush the stream and write its bytes to ``path`` (read once: bytes read in several
        parts do not form one valid .rrd); OSError (with ``path``) if they cannot be."""
        data = self._stream.read(flush=True) or b""
        try:
            with open(self.path, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None


def open_sink(
    rec: rr.RecordingStream,
    mode: str,
    path: Path | None,
    url: str | None,
    blueprint: rrb.Blueprint,
) -> str | RrdFile:
    """Attach ``rec`` to its sink with ``blueprint`` as the default layout; return its address
    (save mode: the ``RrdFile`` to ``write`` at the end)."""
    import rerun as rr

    check_sink(mode, path)
    if mode == "save" and path is not None:
        return RrdFile(rec, Path(path), blueprint)
    if mode == "spawn":
        exe = viewer_executable()
        if exe is None:
            raise ReplayError(
                "no `rerun` viewer executable found beside Python or on PATH; install rerun-sdk "
                "in this environment, or save an .rrd file and open it elsewhere"
            )
        try:
            rr.spawn(executable_path=exe, default_blueprint=blueprint, recording=rec)
        except RuntimeError as exc:
            raise ReplayError(f"cannot spawn the Rerun viewer {exe}: {_first_line(exc)}") from None
        return DEFAULT_URL
    url = url or DEFAULT_URL
    host, port = grpc_address(url)
    if mode == "connect":
        if port is not None and not _listening(host, port):
            raise ReplayError(
                f"no Rerun viewer is listening at {url}; start one with `rerun` or use "
                "the spawn or save mode"
            )
        try:
            rec.connect_grpc(url, default_blueprint=blueprint)
        except RuntimeError as exc:
            raise ReplayError(f"cannot connect to {url}: {_first_line(exc)}") from None
        return url
    grpc_port = port or 9876
    for p in (grpc_port, WEB_PORT):
        if not _port_free(p):
            raise ReplayError(f"port {p} is already in use; stop what uses it or pick another URL")
    served = rec.serve_relay(grpc_port=grpc_port, default_blueprint=blueprint)
    try:
        rr.serve_web_viewer(web_port=WEB_PORT, open_browser=False, connect_to=served)
    except RuntimeError as exc:
        raise ReplayError(f"cannot serve the web viewer: {_first_line(exc)}") from None
    return f"http://127.0.0.1:{WEB_PORT}/?url={quote(served, safe='')}"


def viewer_executable() -> str | None:
    """The `rerun` executable beside the running Python (a venv), else the one on PATH."""
    beside = Path(sys.executable).with_name("rerun")
    if beside.is_file():
        return str(beside)
    return shutil.which("rerun")


def grpc_address(url: str) -> tuple[str, int | None]:
    """(host, port) of a rerun gRPC URL such as rerun+http://127.0.0.1:9876/proxy."""
    parts = urlsplit(url)
    if parts.scheme not in GRPC_SCHEMES or not parts.hostname:
        raise ReplayError(
            f"invalid Rerun URL {url!r}; expected e.g. {DEFAULT_URL} "
            f"(scheme one of {list(GRPC_SCHEMES)})"
        )
    try:
        return parts.hostname, parts.port
    except ValueError:
        raise ReplayError(f"invalid port in the Rerun URL {url!r}") from None


def serve_until_interrupted() -> None:
    """Keep the process (and so the gRPC and web servers) alive until Ctrl-C."""
    try:
        while True:
            time.sleep(3600.0)
    except KeyboardInterrupt:
        pass


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S):
            return True
    except OSError:
        return False


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
