"""Safe output files: nothing lost, nothing half-written, every failure one clear error.

:func:`open_output` is what every command's ``-o`` writes through. What it does depends on
what the target is:

- ``-`` or None: standard output (text or binary), flushed and never closed.
- an existing file that is not a regular file (a character or block device, a FIFO, a
  socket): written through directly, as a shell redirection would; no temporary file and no
  rename, so a FIFO's reader gets the data and a device stays a device.
- a symlink: followed; the file it names is replaced atomically and the link stays a link.
- a regular file or a new name: written to a temporary file in the same folder
  (``.NAME.granudisp-PID-RANDOM.part``, hidden and never mistaken for output), flushed,
  fsynced, renamed over the target with :func:`os.replace`, and the folder fsynced. On any
  exception the temporary file is removed and the old target is untouched; two concurrent
  writers each produce a whole file (the last rename wins). A replaced file keeps its mode;
  a new one gets ``0o666 & ~umask``.
- refused before anything is written (:func:`check_target`): an empty path, a path ending in
  ``/`` that is no folder, and a file that is one of the command's inputs.

While a temporary file is open, SIGTERM and SIGINT remove it before the process ends (the
previous handler then runs, or the process dies of the signal: exit status 128 + signum).
SIGKILL cannot be caught, so the temporary files of writers that no longer run are removed the
next time a write to the same target starts (only names matching our exact pattern whose PID
is not alive).

Failures raise :class:`OutputError` (``str()``: ``"PATH: what is wrong"``, one line), never an
``OSError`` traceback. Standard library only; nothing here knows about granular flows.
"""

from __future__ import annotations

import errno
import os
import re
import secrets
import signal
import stat
import sys
import threading
from contextlib import contextmanager
from typing import IO, Iterator

#: Name shown for standard output in messages.
STDOUT_NAME = "<stdout>"

#: Where standard output points after its reader went away (see silence_stdout).
NULL_DEVICE = os.devnull

#: Signals that remove the temporary files before the process ends.
CLEANUP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class OutputError(Exception):
    """An output that cannot be written; ``str()`` is ``"PATH: message"`` on one line.

    ``errno``: the operating system's error number when there is one (``errno.EPIPE`` for a
    reader that went away, which a command may prefer to end quietly on), else None.
    """

    def __init__(self, path: str, message: str, errno: int | None = None):
        self.path, self.message, self.errno = path, message, errno
        super().__init__(f"{path}: {message}")

    @property
    def broken_pipe(self) -> bool:
        return self.errno == errno.EPIPE


# ------------------------------------------------------------------------ temporary names
#: Bytes of the target's name kept in a temporary name, so that a target name near the file
#: system's limit (255 bytes) still leaves room for the ``.granudisp-PID-RANDOM.part`` part.
NAME_BYTES_KEPT = 150


def _name_part(target_name: str) -> str:
    return target_name.encode("utf-8", "surrogateescape")[:NAME_BYTES_KEPT].decode("utf-8", "ignore")


def temporary_name(target_name: str, pid: int | None = None) -> str:
    """``.NAME.granudisp-PID-RANDOM.part``: hidden, recognisably ours, never a valid output name
    (NAME cut to :data:`NAME_BYTES_KEPT` bytes)."""
    return f".{_name_part(target_name)}.granudisp-{os.getpid() if pid is None else pid}-{secrets.token_hex(4)}.part"


def _temporary_pattern(target_name: str) -> re.Pattern:
    return re.compile(rf"\.{re.escape(_name_part(target_name))}\.granudisp-(?P<pid>[0-9]+)-[0-9a-f]{{8}}\.part")


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    return True


def remove_stale_temporaries(target: str) -> list[str]:
    """Remove the temporary files of dead writers next to ``target``; return their paths.

    Only names matching :func:`temporary_name` for this target whose PID is no longer alive are
    touched (a live writer's file, ours or another process's, is left alone).
    """
    folder, name = os.path.split(target)
    pattern = _temporary_pattern(name)
    removed = []
    try:
        entries = os.listdir(folder or ".")
    except OSError:
        return removed
    for entry in entries:
        match = pattern.fullmatch(entry)
        if match and not _pid_alive(int(match["pid"])):
            path = os.path.join(folder, entry)
            try:
                os.unlink(path)
                removed.append(path)
            except OSError:  # another writer removed it first, or no permission: not ours to fight over
                pass
    return removed


# ------------------------------------------------------------------------------ signals
_live_temporaries: set[str] = set()
_previous_handlers: dict[int, object] = {}
_lock = threading.Lock()


def _remove_live_temporaries() -> None:
    for path in list(_live_temporaries):
        try:
            os.unlink(path)
        except OSError:
            pass
        _live_temporaries.discard(path)


def _on_signal(signum, frame):
    _remove_live_temporaries()
    previous = _previous_handlers.get(signum, signal.SIG_DFL)
    _restore_handlers()
    if callable(previous):  # e.g. Python's KeyboardInterrupt for SIGINT, or the application's own
        previous(signum, frame)
        return
    # SIG_DFL: die of the signal, so the parent sees the conventional status 128 + signum.
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def _install_handlers() -> None:
    if threading.current_thread() is not threading.main_thread() or _previous_handlers:
        return
    for signum in CLEANUP_SIGNALS:
        previous = signal.getsignal(signum)
        if previous in (signal.SIG_IGN, None):  # ignored (nohup) or set outside Python: leave it
            continue
        _previous_handlers[signum] = previous
        signal.signal(signum, _on_signal)


def _restore_handlers() -> None:
    if threading.current_thread() is not threading.main_thread():
        return
    for signum, previous in list(_previous_handlers.items()):
        if signal.getsignal(signum) is _on_signal:
            signal.signal(signum, previous)
    _previous_handlers.clear()


def _register(path: str) -> None:
    with _lock:
        _live_temporaries.add(path)
        _install_handlers()


def _unregister(path: str) -> None:
    with _lock:
        _live_temporaries.discard(path)
        if not _live_temporaries:
            _restore_handlers()


# ------------------------------------------------------------------------------- errors
def _describe(error: OSError) -> str:
    return error.strerror or type(error).__name__


def _folder_problem(folder: str) -> str:
    """Why a file cannot be created in ``folder``, in words (``""`` when no reason is visible)."""
    folder = folder or "."
    if not os.path.lexists(folder):
        return f" (the folder '{folder}{os.sep}' does not exist)"
    if not os.path.isdir(folder):
        return f" ('{folder}' is not a folder)"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f" (the folder '{folder}{os.sep}' is not writable)"
    return ""


def _write_error(path: str, error: OSError, folder: str | None = None) -> OutputError:
    if error.errno == errno.EPIPE:
        return OutputError(path, "cannot write: the reader closed the pipe (Broken pipe)", error.errno)
    detail = _folder_problem(folder) if folder is not None and error.errno in (
        errno.ENOENT, errno.ENOTDIR, errno.EACCES, errno.EPERM, errno.EROFS) else ""
    return OutputError(path, f"cannot write: {_describe(error)}{detail}", error.errno)


class _GuardedFile:
    """A file object whose write errors become :class:`OutputError` (and are remembered, so
    the error is reported even when a library wraps it in its own exception)."""

    def __init__(self, file: IO, shown: str):
        self._file, self._shown = file, shown
        self.failure: OutputError | None = None

    def _fail(self, error: OSError) -> OutputError:
        self.failure = _write_error(self._shown, error)
        return self.failure

    def write(self, data):
        try:
            return self._file.write(data)
        except OSError as error:
            raise self._fail(error) from None

    def writelines(self, lines):
        for line in lines:
            self.write(line)

    def flush(self):
        try:
            self._file.flush()
        except OSError as error:
            raise self._fail(error) from None

    def close(self):  # the context manager closes; a caller's close is only a flush
        self.flush()

    def writable(self) -> bool:
        return True

    def __getattr__(self, name):
        return getattr(self._file, name)


# ------------------------------------------------------------------------------ writing
def check_target(target, inputs=()) -> None:
    """Refuse, before anything is written, an output path that cannot be what was meant: empty
    (``-o ''``), ending in ``/`` without being a folder (``-o new.csv/``), a folder, in a folder
    that does not exist or is no folder, or the same file as one of ``inputs`` (the command's
    input paths; ``-`` and non-paths are skipped). ``target`` ``"-"`` or None (standard output)
    passes. Raises :class:`OutputError`."""
    if target is None or (isinstance(target, str) and target == "-"):
        return
    shown = os.fspath(target)
    if isinstance(shown, bytes):
        shown = os.fsdecode(shown)
    if shown == "":
        raise OutputError("''", "empty output path (expected a file name)")
    if shown.endswith(("/", os.sep)) and not os.path.isdir(shown):
        raise OutputError(shown, "cannot write: ends with '/' but is not a folder (expected a file name)")
    try:
        info = os.stat(shown)
    except OSError:
        # a new name is no input; a folder that is missing or no folder is said now, before the
        # command's work (a plot computed for seconds first), as open_output says it after
        folder = os.path.dirname(shown)
        if folder and not os.path.isdir(folder):
            what = "No such file or directory" if not os.path.lexists(folder) else "Not a directory"
            raise OutputError(shown, f"cannot write: {what}{_folder_problem(folder)}") from None
        return  # open_output says what else is wrong
    if stat.S_ISDIR(info.st_mode):
        raise OutputError(shown, "cannot write: is a folder (expected a file name)")
    if not stat.S_ISREG(info.st_mode):
        return  # a device or FIFO is written through, nothing replaced
    for given in inputs:
        if given is None or not isinstance(given, (str, bytes, os.PathLike)) or os.fspath(given) in ("-", b"-"):
            continue
        try:
            same = os.path.samefile(given, shown)
        except (OSError, ValueError):  # (a NUL in a name read from a scenario: no such file)
            continue
        if same:
            raise OutputError(shown, f"would overwrite its own input {os.fsdecode(os.fspath(given))} (expected "
                              "another file name for the output)")


@contextmanager
def open_output(target, mode: str = "w", *, encoding: str = "utf-8", newline: str | None = None,
                inputs=()) -> Iterator[IO]:
    """Open ``target`` for writing as described in the module docstring; yield a file object.

    ``target``: a path, ``"-"`` or None (standard output). ``mode``: ``"w"`` (text, in
    ``encoding``, ``newline`` as for :func:`open`) or ``"wb"``. ``inputs``: the command's input
    paths, which the output must not replace (:func:`check_target`). Raises :class:`OutputError`
    for anything that stops the output being written whole; an exception from the body
    propagates unchanged after the temporary file is removed.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', not {mode!r}")
    binary = mode == "wb"
    if target is None or (isinstance(target, str) and target == "-"):
        yield from _write_stdout(binary)
        return
    check_target(target, inputs)
    shown = os.fspath(target)
    if isinstance(shown, bytes):
        shown = os.fsdecode(shown)
    try:
        info = os.stat(shown)  # follows symlinks
    except FileNotFoundError:
        info = None
    except OSError as error:
        raise _write_error(shown, error, os.path.dirname(shown)) from None
    if info is not None and stat.S_ISDIR(info.st_mode):
        raise OutputError(shown, "cannot write: is a folder (expected a file name)")
    if info is not None and not stat.S_ISREG(info.st_mode):
        yield from _write_through(shown, binary, encoding, newline)
    else:
        yield from _write_atomically(shown, info, binary, encoding, newline)


def _write_stdout(binary: bool):
    if sys.stdout is None:  # the process was started with file descriptor 1 closed
        raise OutputError(STDOUT_NAME, "cannot write: standard output is closed")
    stream = sys.stdout.buffer if binary else sys.stdout
    guarded = _GuardedFile(stream, STDOUT_NAME)
    try:
        yield guarded
        guarded.flush()
    except OutputError as error:
        if error.broken_pipe:
            silence_stdout()
        raise
    except OSError as error:  # a library that wrapped the write itself
        raise (guarded.failure or _write_error(STDOUT_NAME, error)) from None


def silence_stdout() -> None:
    """After EPIPE, point fd 1 at the null device so the interpreter's final flush of the
    unwritten buffer does not print a second error (the recipe of Python's signal docs).
    A command that meets EPIPE outside :func:`open_output` (a notice to stdout) calls it too."""
    try:
        null = os.open(NULL_DEVICE, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError):
        pass


def _write_through(path: str, binary: bool, encoding: str, newline: str | None):
    """A device, FIFO or socket: open it and write, as ``> path`` in a shell would."""
    try:
        file = open(path, "wb" if binary else "w", **({} if binary else {"encoding": encoding, "newline": newline}))
    except OSError as error:
        raise _write_error(path, error) from None
    guarded = _GuardedFile(file, path)
    try:
        yield guarded
        guarded.flush()
    except OSError as error:
        raise (guarded.failure or _write_error(path, error)) from None
    finally:
        try:
            file.close()
        except OSError as error:  # the last buffered bytes could not be written
            if sys.exc_info()[0] is None:
                raise _write_error(path, error) from None


def _write_atomically(shown: str, info: os.stat_result | None, binary: bool, encoding: str,
                      newline: str | None):
    """A regular file or a new name: temporary file, fsync, rename, fsync of the folder."""
    real = os.path.realpath(shown)  # a symlink's file is replaced, the link stays
    folder, name = os.path.split(real)
    remove_stale_temporaries(real)
    temporary = os.path.join(folder, temporary_name(name))
    create_mode = 0o666 if info is None else stat.S_IMODE(info.st_mode)
    _register(temporary)
    try:
        try:
            fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, create_mode)
        except OSError as error:
            raise _write_error(shown, error, os.path.dirname(shown) if real == os.path.abspath(shown)
                               else folder) from None
        if info is not None:  # keep the mode (os.open applied the umask) and, for root, the owner
            try:
                os.fchmod(fd, create_mode)
                if (info.st_uid, info.st_gid) != (os.geteuid(), os.getegid()):
                    os.fchown(fd, info.st_uid, info.st_gid)
            except OSError:
                pass
        file = os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": encoding, "newline": newline}))
        guarded = _GuardedFile(file, shown)
        try:
            try:
                yield guarded
                guarded.flush()
                os.fsync(file.fileno())
            except OSError as error:
                raise (guarded.failure or _write_error(shown, error)) from None
            finally:
                try:
                    file.close()
                except OSError:
                    pass  # flushed above on success; on failure the temporary file goes anyway
            try:
                os.replace(temporary, real)
            except OSError as error:
                raise _write_error(shown, error, folder) from None
            _fsync_folder(folder)
        except BaseException:
            try:
                os.unlink(temporary)
            except OSError:
                pass
            raise
    finally:
        _unregister(temporary)


def _fsync_folder(folder: str) -> None:
    """Make the rename durable; some file systems cannot fsync a folder, which is no error."""
    try:
        fd = os.open(folder or ".", os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
