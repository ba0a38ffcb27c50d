"""The output discipline of every gpdmp command: outputs never destroy data.

A command declares its outputs (and its inputs) in an ``OutputRun`` **before** it computes:
each path is resolved (a symlink is written through: its target is replaced, the link stays),
and the run refuses — with one ``OutputError`` line — two outputs that are one file, an output
that is one of the inputs, an output that exists and is not a regular file (a folder, FIFO,
device or socket; an existing folder output must hold nothing but a ROS 2 bag that gpdmp
wrote, ``io.bag_folder``, and may neither hold an input nor be or hold the current folder),
a read-only output unless
``force`` (which keeps its mode), and a folder that does not exist or is not writable. Stale temp
files that a killed gpdmp left beside an output are removed then, if their writer is gone.

Inside ``with run:`` every writer (``AtomicFiles``, ``atomic_h5``, ``write_bytes_atomic``, a
temp folder) writes to a temp file beside its target, named ``.<target>.<pid>.<random>.tmp``;
nothing is published until the block ends without an exception: then every temp file is
synced and renamed onto its target (SIGINT and SIGTERM are held back for those few renames), an
existing target keeping its file mode. On any exception, SIGINT or SIGTERM every temp file is
removed and every target is byte-for-byte as it was. Every HDF5 file of a run carries the
run's id (root attribute ``run_id``); other writers take it from ``OutputRun.run_id``. A
writer used outside a run publishes at once, with the same checks (``force`` off).

A run holds an exclusive ``fcntl.flock`` on a lock file beside each of its outputs,
``.<target>.gpdmp-lock``, from the start of its ``with`` block (before anything is staged)
until its set is published or discarded: a second run onto any of the same outputs waits for
it (a ``GpdmpWarning`` says so once; at most ``LOCK_WAIT_S``, then one ``OutputError`` line
naming the lock and its holder's PID), so two runs can never publish a mixed set. The locks
are taken in the order of the outputs' real paths (no deadlock between two runs that share
several outputs); the holder removes its lock files when it is done (a waiter that then holds
a removed file opens the new one again), and a lock file of a SIGKILLed run is an empty file
that the next run locks and removes (the kernel released the lock with the process).

Every OS error while the outputs are written or published (a full disk, a quota, an I/O
error) is one ``OutputError`` naming the file (``write_error``). HDF5 never sees such an
error: ``atomic_h5`` hands h5py a file object (``_H5Sink``) that notes the first failed write
and skips the rest, and the error is raised once the h5py file is closed — an error inside
HDF5's own writes would be printed from h5py's deallocators ("Exception ignored") and leaves
the library in a state in which closing the file crashes the process (HDF5 2.0, measured:
exit 139 on a full 16 MiB file system).

Only SIGKILL (or a power cut) between two renames can leave a set of outputs mixed from two
runs; the run ids show it (``io.run_ids``), and the ``.tmp`` files it leaves are
removed by the next run on the same output.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import fcntl
import glob
import io
import os
import shutil
import signal
import stat
import tempfile
import threading
import time
import uuid
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from gpdmp_cli.errors import GpdmpWarning, OutputError, os_error_line
from gpdmp_cli.io.bag_folder import BAG_METADATA, previous_bag_problem

if TYPE_CHECKING:  # h5py is imported by atomic_h5 itself: the CLI imports this module first
    import h5py

SCHEMA_MAJOR = 1
SCHEMA_VERSION = "1.0"
TEMP_SUFFIX = ".tmp"
OLD_SUFFIX = ".old" + TEMP_SUFFIX  # an old folder output set aside while the new one moves in
LOCK_SUFFIX = ".gpdmp-lock"
#: How long a run waits for another run that writes the same outputs [s]: that run holds its
#: locks only while it writes and publishes (seconds; the bundled Exp 2 replay: ~3 s).
LOCK_WAIT_S = 60.0
#: Poll interval while waiting for a lock [s].
LOCK_POLL_S = 0.02
__all__ = ["BAG_METADATA"]  # re-exported: the file a ROS 2 bag folder holds (io.bag_folder)

_RUN: contextvars.ContextVar[OutputRun | None] = contextvars.ContextVar("gpdmp_run", default=None)


@dataclass(frozen=True)
class Output:
    """One output a command writes: ``label`` names it for the user (e.g. "--output"),
    ``path`` as given; ``folder``: a folder output (a ROS 2 bag)."""

    label: str
    path: Path
    folder: bool = False


@dataclass(frozen=True)
class _Target:
    label: str
    path: Path  # as given
    real: Path  # where the bytes go (symlinks followed)
    folder: bool
    mode: int | None  # the existing target's permission bits (kept when it is replaced)


def new_run_id() -> str:
    """A fresh run id: 32 hex digits."""
    return uuid.uuid4().hex


def real_path(path: str | Path) -> Path:
    """Where writing ``path`` puts the bytes: symlinks (of the file and of its folders)
    followed, relative parts resolved."""
    return Path(os.path.realpath(Path(path).expanduser()))


def _same_file(a: Path, b: Path) -> bool:
    if a == b:
        return True
    with contextlib.suppress(OSError):
        return os.path.samefile(a, b)  # hard links
    return False


def _inside(path: Path, folder: Path) -> bool:
    """``path`` is ``folder`` or lies somewhere inside it (both real paths)."""
    return path == folder or folder in path.parents or _same_file(path, folder)


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"),
                       (stat.S_ISBLK, "a device")):  # fmt: skip
        if test(mode):
            return name
    return "not a regular file"


def check_folder(path: str | Path) -> Path:
    """The real folder ``path`` would be written in; OutputError if it does not exist, is not
    a folder or is not writable."""
    p = Path(path)
    folder = real_path(p).parent
    if not folder.exists():
        raise OutputError(f"cannot write {p}: folder {p.parent} does not exist")
    if not folder.is_dir():
        raise OutputError(f"cannot write {p}: {p.parent} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(
            f"cannot write {p}: no permission to write in folder {folder}; choose another folder"
        )
    return folder


def _check_holds_nothing_used(out: Output, real: Path, inputs: Mapping[str, str | Path]) -> None:
    """A folder output may hold no input and may not be or hold the current folder (replacing
    it would destroy them); else OutputError."""
    for label, path in inputs.items():
        if _inside(real_path(path), real):
            raise OutputError(
                f"{out.label} {out.path} holds the {label} {path}: replacing the folder would "
                "destroy it; choose another name"
            )
    if _inside(real_path(os.getcwd()), real):
        raise OutputError(
            f"{out.label} {out.path} is (or holds) the current folder: replacing it would "
            "destroy what is in it; choose another name"
        )


def _check_target(out: Output, force: bool, inputs: Mapping[str, str | Path] = {}) -> _Target:
    """The resolved target of ``out``; OutputError if it cannot be written."""
    p = Path(out.path)
    check_folder(p)
    real = real_path(p)
    mode = None
    if out.folder:
        _check_holds_nothing_used(out, real, inputs)
    if os.path.lexists(real):
        st = os.stat(real)
        if out.folder:
            problem = (previous_bag_problem(real) if stat.S_ISDIR(st.st_mode)
                       else f"it is {_kind(st.st_mode)}")  # fmt: skip
            if problem is not None:
                raise OutputError(
                    f"{out.label} {p} exists and is not a ROS 2 bag folder that gpdmp wrote "
                    f"({problem}); it is replaced only if it holds nothing but such a bag: "
                    "choose another name"
                )
        elif not stat.S_ISREG(st.st_mode):
            raise OutputError(f"{out.label} {p} exists and is {_kind(st.st_mode)}; choose "
                              "another name")  # fmt: skip
        mode = stat.S_IMODE(st.st_mode)
        if not mode & stat.S_IWUSR and not force:
            raise OutputError(
                f"{out.label} {p} is read-only (mode {mode:04o}); use --force to replace it "
                "(it keeps its mode)"
            )
    return _Target(out.label, p, real, out.folder, mode)


def check_outputs(
    outputs: Sequence[Output], inputs: Mapping[str, str | Path] = {}, force: bool = False
) -> tuple[_Target, ...]:
    """Resolve and check every output (see the module text); ``inputs``: {label: path}."""
    targets: list[_Target] = []
    for out in outputs:
        t = _check_target(out, force, inputs)
        for other in targets:
            if _same_file(t.real, other.real):
                raise OutputError(
                    f"{other.label} and {t.label} are the same file ({t.path}); give each its "
                    "own name"
                )
        for label, path in inputs.items():
            if _same_file(t.real, real_path(path)):
                raise OutputError(
                    f"{t.label} {t.path} is the {label}: writing it would destroy it; choose "
                    "another name"
                )
        targets.append(t)
    for t in targets:
        remove_stale_temps(t.real)
    return tuple(targets)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _temp_pid(target: Path, temp: Path) -> int | None:
    """The writer PID in a temp name ``.<target>.<pid>.<random>.tmp``; None if not ours."""
    rest = temp.name[len(target.name) + 2 : -len(TEMP_SUFFIX)]
    pid, dot, _ = rest.partition(".")
    return int(pid) if dot and pid.isdigit() else None


def remove_stale_temps(target: str | Path) -> list[Path]:
    """Remove the temp files (and folders) that gpdmp processes which no longer run left
    beside ``target`` (an old folder output they had set aside is moved back if the target is
    missing); the ones removed or moved back."""
    target = Path(target)
    pattern = glob.escape(str(target.parent / f".{target.name}.")) + "*" + TEMP_SUFFIX
    removed = []
    for name in glob.glob(pattern):
        temp = Path(name)
        pid = _temp_pid(target, temp)
        if pid is None or pid == os.getpid() or _alive(pid):
            continue
        with contextlib.suppress(OSError):
            if temp.name.endswith(OLD_SUFFIX) and not os.path.lexists(target):
                os.rename(temp, target)  # its writer died between the two renames
            elif temp.is_dir() and not temp.is_symlink():
                shutil.rmtree(temp)
            else:
                temp.unlink()
            removed.append(temp)
    return removed


def _new_temp(target: Path, folder: bool = False) -> str:
    prefix = f".{target.name}.{os.getpid()}."
    try:
        if folder:
            return tempfile.mkdtemp(prefix=prefix, suffix=TEMP_SUFFIX, dir=target.parent)
        fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=TEMP_SUFFIX, dir=target.parent)
    except OSError as exc:
        raise OutputError(
            f"cannot write {target}: {exc.strerror} in folder {target.parent}"
        ) from None
    os.close(fd)
    return tmp


def _sync(path: str) -> None:
    if os.path.isdir(path):
        for root, _dirs, files in os.walk(path):
            for name in files:
                _sync(os.path.join(root, name))
        _sync_folder(path)
        return
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def _sync_folder(path: str | Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _remove(path: str) -> None:
    with contextlib.suppress(OSError):
        if os.path.isdir(path) and not os.path.islink(path):
            shutil.rmtree(path)
        else:
            os.unlink(path)


def write_error(path: str | Path, exc: OSError) -> OutputError:
    """The one-line error for an OS error while ``path`` was written: "cannot write PATH:
    No space left on device (free space on that disk or write elsewhere)"."""
    reason = os_error_line(OSError(exc.errno, exc.strerror or str(exc)))
    return OutputError(f"cannot write {path}: {reason}")


def lock_path(target: str | Path) -> Path:
    """The lock file of an output: ``.<name>.gpdmp-lock`` in the output's (real) folder."""
    real = real_path(target)
    return real.parent / f".{real.name}{LOCK_SUFFIX}"


def _holder(fd: int) -> str:
    with contextlib.suppress(OSError, ValueError):
        pid = os.pread(fd, 32, 0).decode("ascii").strip()
        if pid.isdigit():
            return f" (PID {pid})"
    return ""


def _lock(target: Path, deadline: float) -> int:
    """An open descriptor of ``target``'s lock file, exclusively locked (``flock``); waits
    until ``deadline`` (``time.monotonic``), then OutputError."""
    path = lock_path(target)
    warned = False
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise OutputError(f"cannot lock {target}: cannot create {path}: "
                              f"{os_error_line(exc)}") from None  # fmt: skip
        try:
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() >= deadline:
                        raise OutputError(
                            f"another gpdmp run{_holder(fd)} is still writing {target} after "
                            f"{LOCK_WAIT_S:g} s (it holds the lock {path}); wait for it to "
                            "end or choose other outputs"
                        ) from None
                    if not warned:
                        warnings.warn(
                            f"another gpdmp run{_holder(fd)} is writing {target} (lock "
                            f"{path}); waiting up to {LOCK_WAIT_S:g} s for it to finish",
                            GpdmpWarning,
                            stacklevel=4,
                        )
                        warned = True
                    time.sleep(LOCK_POLL_S)
            with contextlib.suppress(OSError):
                if os.fstat(fd).st_ino == os.stat(path).st_ino:  # not removed by its holder
                    with contextlib.suppress(OSError):  # a full disk: no PID, still a lock
                        os.ftruncate(fd, 0)
                        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                    return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # its holder removed it when done: lock the new one


def _unlock(target: Path, fd: int) -> None:
    """Remove ``target``'s lock file (while it is held: a waiter sees the removal and opens a
    new one) and release the lock."""
    with contextlib.suppress(OSError):
        os.unlink(lock_path(target))
    os.close(fd)


def _publish_one(tmp: str, t: _Target) -> None:
    """Give ``tmp`` the target's mode (a new file: the usual mode, umask applied) and move it
    onto the target."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, t.mode if t.mode is not None else (0o777 if t.folder else 0o666) & ~umask)
    if t.folder and os.path.isdir(t.real):
        # a folder cannot be renamed onto a non-empty one: the old one steps aside first, under
        # a name that a later run moves back if this one dies before the second rename
        old = tempfile.mkdtemp(prefix=f".{t.real.name}.{os.getpid()}.", suffix=OLD_SUFFIX,
                               dir=t.real.parent)  # fmt: skip
        os.rmdir(old)
        os.rename(t.real, old)
        os.rename(tmp, t.real)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, t.real)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM wait until the block has run (they are delivered after it).

    Blocking them (``pthread_sigmask``) holds them for this thread only: a signal that the
    kernel hands to another thread (Rerun's, numba's) would still run the Python handler in
    the main thread at its next step, in the middle of the renames. So the main thread's
    handlers are also swapped for one that only notes the signal, which is raised again,
    to the real handler, once the block has run."""
    held = (signal.SIGINT, signal.SIGTERM)
    came: list[int] = []
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in held:
            previous[sig] = signal.signal(sig, lambda signum, frame: came.append(signum))
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
        if came:
            signal.raise_signal(came[0])


class OutputRun:
    """The outputs of one command run, checked at construction (before the computation) and
    published together when ``with run:`` ends normally (see the module text)."""

    def __init__(
        self,
        outputs: Sequence[Output],
        inputs: Mapping[str, str | Path] = {},
        force: bool = False,
        run_id: str | None = None,
    ) -> None:
        self.run_id = run_id or new_run_id()
        self.force = force
        self.published = False
        _LATEST[:] = [self]  # until it publishes, the process's outputs are not complete
        self._inputs = dict(inputs)
        self._targets = list(check_outputs(outputs, inputs, force))
        self._pending: list[tuple[str, _Target]] = []
        self._locks: list[tuple[Path, int]] = []  # (real target, locked descriptor)
        self._token: contextvars.Token[OutputRun | None] | None = None

    @property
    def outputs(self) -> list[Path]:
        """The declared outputs, as given."""
        return [t.path for t in self._targets]

    def _target(self, path: str | Path, folder: bool) -> _Target:
        real = real_path(path)
        for t in self._targets:
            if _same_file(t.real, real):
                return t
        # an output the command did not declare: checked now, against the others too
        (t,) = check_outputs([Output(str(path), Path(path), folder)], self._inputs, self.force)
        for other in self._targets:
            if _same_file(t.real, other.real):
                raise OutputError(f"{other.label} and {path} are the same file")
        self._targets.append(t)
        if self._token is not None:  # the run's block is active: its outputs are locked
            self._take_locks([t])
        return t

    def temp_for(self, path: str | Path, folder: bool = False) -> str:
        """A new temp file (``folder``: a temp folder) beside ``path``, published onto it at
        the end of the run; its path."""
        t = self._target(path, folder)
        for _tmp, done in self._pending:
            if done is t:
                raise OutputError(f"{path} is written twice in one run")
        tmp = _new_temp(t.real, folder)
        self._pending.append((tmp, t))
        return tmp

    def temp_of(self, path: str | Path) -> str | None:
        """The temp file written for ``path`` in this run so far (None: not written)."""
        real = real_path(path)
        return next((tmp for tmp, t in self._pending if _same_file(t.real, real)), None)

    def discard(self) -> None:
        """Remove every temp file of the run (the targets stay as they were)."""
        for tmp, _ in self._pending:
            _remove(tmp)
        self._pending.clear()

    def publish(self) -> None:
        """Sync every temp file, then move each onto its target (signals held meanwhile)."""
        for tmp, t in self._pending:
            try:
                _sync(tmp)
            except OSError as exc:
                raise write_error(t.path, exc) from None
        with _signals_held():
            for tmp, t in self._pending:
                _publish_one(tmp, t)
            for folder in {t.real.parent for _, t in self._pending}:
                _sync_folder(folder)
            self.published = True  # before a held signal is delivered
        self._pending.clear()

    def _take_locks(self, targets: Sequence[_Target]) -> None:
        deadline = time.monotonic() + LOCK_WAIT_S
        for t in sorted(targets, key=lambda t: str(t.real)):
            if all(not _same_file(t.real, held) for held, _fd in self._locks):
                self._locks.append((t.real, _lock(t.real, deadline)))

    def _release_locks(self) -> None:
        while self._locks:
            _unlock(*self._locks.pop())

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the locks of the run's outputs for the block (e.g. to read the set they form
        without another run publishing meanwhile); waits as ``with run:`` does."""
        self._take_locks(self._targets)
        try:
            yield
        finally:
            self._release_locks()

    def __enter__(self) -> OutputRun:
        self._take_locks(self._targets)
        self._token = _RUN.set(self)
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if self._token is not None:
            _RUN.reset(self._token)
            self._token = None
        try:
            if exc_type is None:
                self.publish()
        finally:
            try:
                self.discard()
            finally:
                self._release_locks()


_LATEST: list[OutputRun] = []  # the run this process started last (at most one)


def outputs_complete() -> list[Path] | None:
    """The outputs of the run this process started last, if it has published them (a
    signal after that finds the command's work done); None if it has not (or none ran)."""
    latest = _LATEST[0] if _LATEST else None
    return latest.outputs if latest is not None and latest.published else None


def forget_runs() -> None:
    """Start afresh for ``outputs_complete`` (a new command in this process)."""
    _LATEST.clear()


def current_run() -> OutputRun | None:
    """The run whose ``with`` block is active (None outside any)."""
    return _RUN.get()


class AtomicFiles:
    """A group of output files written together: ``open(target)`` gives a file object on a
    temp file beside ``target``. Inside an ``OutputRun`` the files join the run (published at
    its end); outside one, leaving the ``with`` block normally publishes them at once. An
    exception removes them and leaves every target as it was."""

    def __init__(self) -> None:
        run = current_run()
        self._run = run if run is not None else OutputRun([])
        self._own = run is None

    def __enter__(self) -> AtomicFiles:
        return self

    @property
    def run_id(self) -> str:
        return self._run.run_id

    def temp_for(self, target: str | Path) -> str:
        """A temp file beside ``target`` (registered for publishing); its path."""
        return self._run.temp_for(target)

    def open(self, target: str | Path, mode: str = "w", encoding: str | None = None) -> IO[Any]:
        """A file object on the temp file of ``target`` (text mode "w" or binary "wb")."""
        return open(self.temp_for(target), mode, encoding=encoding)

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if self._own:
            self._run.__exit__(exc_type, exc, tb)
        elif exc_type is not None:
            self._run.discard()


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (on any exception ``path`` is left as it was)."""
    with AtomicFiles() as out:
        tmp = out.temp_for(path)
        try:
            with open(tmp, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            raise write_error(path, exc) from None


class _H5Sink(io.RawIOBase):
    """The file object h5py writes a temp file through (its "fileobj" driver): the first OS
    error of a write is kept in ``error`` and reported as success, and later writes only
    move the position — so HDF5 never meets a failed write (see the module text). The file
    is incomplete then; ``atomic_h5`` raises ``error`` once h5py has closed it."""

    def __init__(self, path: str) -> None:
        super().__init__()
        self._f = open(path, "r+b", buffering=0)  # closed by close()
        self.error: OSError | None = None

    def readable(self) -> bool:
        return True

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, pos: int, whence: int = os.SEEK_SET) -> int:
        return self._f.seek(pos, whence)

    def tell(self) -> int:
        return self._f.tell()

    def readinto(self, buffer: Any) -> int:
        return self._f.readinto(buffer) or 0

    def write(self, data: Any) -> int:
        size = memoryview(data).nbytes
        if self.error is None:
            try:
                written = self._f.write(data)
                if written == size:
                    return size
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # a short write
            except OSError as exc:
                self.error = exc
        self._f.seek(size, os.SEEK_CUR)
        return size

    def truncate(self, size: int | None = None) -> int:
        if self.error is None:
            try:
                return self._f.truncate(size)
            except OSError as exc:
                self.error = exc
        return self.tell() if size is None else size

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._f.close()
        super().close()


@contextlib.contextmanager
def atomic_h5(path: str | Path, fmt: str) -> Iterator[h5py.File]:
    """Write an HDF5 file atomically; the root gets the attributes ``format`` (= ``fmt``),
    ``schema_version`` and ``run_id``. An OS error while it is written is one OutputError
    (``write_error``), raised once the file is closed; the h5py file is closed (and with it
    every h5py object of it) before its temp file is removed, also on an error."""
    import h5py  # here: `gpdmp --help` imports this module (cli.common) and needs no HDF5

    with AtomicFiles() as out:
        tmp = out.temp_for(path)
        sink = _H5Sink(tmp)
        try:
            f = h5py.File(sink, "w")
            try:
                f.attrs["format"] = fmt
                f.attrs["schema_version"] = SCHEMA_VERSION
                f.attrs["run_id"] = out.run_id
                yield f
            finally:
                f.close()  # closes every object of the file: none outlives it
        except Exception:
            if sink.error is not None:  # HDF5 stumbled over the holes the failed writes left
                raise write_error(path, sink.error) from None
            raise
        finally:
            sink.close()
        if sink.error is not None:
            raise write_error(path, sink.error)


@contextlib.contextmanager
def atomic_folder(path: str | Path) -> Iterator[tuple[Path, str]]:
    """Write a folder output (a ROS 2 bag) atomically: yields (a temp folder path that does
    not exist yet — writers such as rosbags create their folder themselves —, the run id); the
    folder is published onto ``path`` with the run (or at the end of the block outside one)."""
    with AtomicFiles() as out:
        tmp = out._run.temp_for(path, folder=True)
        os.rmdir(tmp)
        yield Path(tmp), out.run_id
