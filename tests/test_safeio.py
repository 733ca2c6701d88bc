"""safeio.open_output: atomic replacement, special files written through, signals, stale
temporary files, concurrent writers, and every failure as one OutputError.

Special files (FIFO, symlink, character devices) are made inside pytest's tmp_path; the
system's /dev is never opened by these tests. Subprocesses synchronise on a line they print
("ready") instead of on sleeps, so no test depends on the machine's speed.
"""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
import textwrap
import threading

import pytest

from granudisp import safeio
from granudisp.safeio import OutputError, open_output

PYTHON = sys.executable


def leftovers(folder) -> list[str]:
    """Our temporary files in ``folder``."""
    return sorted(name for name in os.listdir(folder) if ".granudisp-" in name and name.endswith(".part"))


def umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ---------------------------------------------------------------------- regular files
def test_new_file_gets_the_content_and_the_default_mode(tmp_path):
    target = tmp_path / "out.csv"
    with open_output(target) as out:
        out.write("a,b\n1,2\n")
    assert target.read_text() == "a,b\n1,2\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask()
    assert leftovers(tmp_path) == []


def test_replaced_file_keeps_its_mode_and_binary_mode_writes_bytes(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    target.chmod(0o640)
    with open_output(str(target), "wb") as out:
        out.write(b"\x00new")
    assert target.read_bytes() == b"\x00new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640


def test_exception_in_the_body_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with pytest.raises(ZeroDivisionError):  # the body's own exception comes out unchanged
        with open_output(target) as out:
            out.write("half of the new\n" * 10_000)
            1 / 0
    assert target.read_text() == "old\n"
    assert leftovers(tmp_path) == []


def test_temporary_file_sits_beside_the_target_while_writing(tmp_path):
    target = tmp_path / "out.csv"
    with open_output(target) as out:
        out.write("x")
        (name,) = leftovers(tmp_path)
        assert safeio._temporary_pattern("out.csv").fullmatch(name)
        assert not target.exists()  # nothing visible under the output name before the rename
    assert leftovers(tmp_path) == [] and target.read_text() == "x"


def test_mode_other_than_write_is_refused(tmp_path):
    with pytest.raises(ValueError):
        with open_output(tmp_path / "x", "a"):
            pass


def test_signal_handlers_are_restored_after_the_write(tmp_path):
    before = {s: signal.getsignal(s) for s in safeio.CLEANUP_SIGNALS}
    with open_output(tmp_path / "x") as out:
        assert all(signal.getsignal(s) is safeio._on_signal for s in safeio.CLEANUP_SIGNALS)
        out.write("x")
    assert {s: signal.getsignal(s) for s in safeio.CLEANUP_SIGNALS} == before


# ---------------------------------------------------------------------- special files
def test_symlink_is_followed_and_stays_a_link(tmp_path):
    real = tmp_path / "data" / "real.csv"
    real.parent.mkdir()
    real.write_text("stale\n")
    link = tmp_path / "link.csv"
    os.symlink(real, link)
    with open_output(link) as out:
        out.write("fresh\n")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "fresh\n"
    assert leftovers(tmp_path) == [] and leftovers(real.parent) == []


def test_dangling_symlink_creates_the_file_it_names(tmp_path):
    link = tmp_path / "link.csv"
    os.symlink(tmp_path / "new.csv", link)
    with open_output(link) as out:
        out.write("x")
    assert link.is_symlink() and (tmp_path / "new.csv").read_text() == "x"


def test_symlink_to_a_device_writes_through(tmp_path):
    null = tmp_path / "null"
    make_device(null, 1, 3)
    link = tmp_path / "link"
    os.symlink(null, link)
    with open_output(link) as out:
        out.write("discarded")
    assert link.is_symlink() and stat.S_ISCHR(os.lstat(null).st_mode)


def test_a_name_at_the_file_system_limit_still_has_room_for_its_temporary(tmp_path):
    name = "é" * 127  # 254 bytes: a valid name, too long to carry a suffix whole
    with open_output(tmp_path / name) as out:
        out.write("x")
        (temporary,) = leftovers(tmp_path)
        assert len(temporary.encode()) < 255
    assert (tmp_path / name).read_text() == "x" and leftovers(tmp_path) == []


def test_fifo_reader_gets_the_data_and_the_fifo_stays(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(open(fifo, "rb").read()))
    reader.start()
    with open_output(fifo) as out:  # open blocks until the reader has opened its end
        out.write("row\n" * 50_000)
    reader.join(timeout=60)
    assert not reader.is_alive()
    assert received == [b"row\n" * 50_000]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert leftovers(tmp_path) == []


def make_device(path, major, minor):
    """A character device node in tmp_path (the numbers of Linux's null/full devices)."""
    try:
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(major, minor))
        with open(path, "wb"):  # a nodev mount refuses to open device nodes
            pass
    except OSError as error:
        pytest.skip(f"cannot make and open a character device here ({error.strerror})")


def test_null_device_stays_a_device(tmp_path):
    null = tmp_path / "null"
    make_device(null, 1, 3)
    with open_output(null) as out:
        out.write("discarded\n" * 1000)
    assert stat.S_ISCHR(os.lstat(null).st_mode) and os.lstat(null).st_rdev == os.makedev(1, 3)
    assert leftovers(tmp_path) == []


def test_full_device_is_an_output_error_and_stays_a_device(tmp_path):
    full = tmp_path / "full"
    make_device(full, 1, 7)
    with pytest.raises(OutputError) as caught:
        with open_output(full) as out:
            out.write("x" * 100_000)
    assert str(caught.value) == f"{full}: cannot write: No space left on device"
    assert caught.value.errno == errno.ENOSPC and not caught.value.broken_pipe
    assert stat.S_ISCHR(os.lstat(full).st_mode)


def test_a_library_writing_through_the_file_gets_output_error_on_a_full_device(tmp_path):
    """pyarrow's CSV writer (what batch writes with) wraps the file object; the disk-full
    error still comes out as OutputError, and a regular target is written whole."""
    pa = pytest.importorskip("pyarrow")
    import pyarrow.csv as pacsv

    table = pa.table({"a": list(range(50_000)), "b": ["x" * 20] * 50_000})
    good = tmp_path / "out.csv"
    with open_output(good, "wb") as out:
        pacsv.write_csv(table, out)
    assert pacsv.read_csv(good).equals(table)
    full = tmp_path / "full"
    make_device(full, 1, 7)
    with pytest.raises(OutputError, match="No space left on device"):
        with open_output(full, "wb") as out:
            pacsv.write_csv(table, out)


# ------------------------------------------------------------------------------ errors
def test_missing_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError) as caught:
        with open_output("x/out.csv") as out:
            out.write("x")
    assert str(caught.value) == "x/out.csv: cannot write: No such file or directory (the folder 'x/' does not exist)"
    assert caught.value.path == "x/out.csv"


def test_folder_as_target(tmp_path):
    with pytest.raises(OutputError, match=r": cannot write: is a folder \(expected a file name\)$"):
        with open_output(tmp_path):
            pass


def test_file_used_as_a_folder(tmp_path):
    (tmp_path / "plain").write_text("")
    with pytest.raises(OutputError, match=r"plain/out.csv: cannot write: Not a directory \('.*plain' is not a folder\)"):
        with open_output(tmp_path / "plain" / "out.csv"):
            pass


def test_the_early_check_says_what_the_write_would_say(tmp_path, monkeypatch):
    # check_target, which commands call before their work (a plot computes for seconds), refuses a
    # missing folder, a file used as a folder and a folder as the target in open_output's words
    from granudisp.safeio import check_target

    monkeypatch.chdir(tmp_path)
    (tmp_path / "plain").write_text("")
    (tmp_path / "folder").mkdir()
    for target in ("x/out.csv", "plain/out.csv", "folder"):
        with pytest.raises(OutputError) as early:
            check_target(target)
        with pytest.raises(OutputError) as late:
            with open_output(target):
                pass
        assert str(early.value) == str(late.value), target
    check_target("new.csv")  # a new name in an existing folder passes
    assert not (tmp_path / "new.csv").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(OutputError, match=r"cannot write: Permission denied \(the folder '.*ro/' is not writable\)"):
            with open_output(folder / "out.csv"):
                pass
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("number, words", [(errno.EACCES, "Permission denied"),
                                           (errno.EROFS, "Read-only file system")])
def test_folder_refusing_the_temporary_file(tmp_path, monkeypatch, number, words):
    """A read-only folder or file system, simulated (as root, chmod does not stop writes)."""
    real_open = os.open

    def refuse(path, flags, *args, **kwargs):
        if ".granudisp-" in str(path):
            raise OSError(number, os.strerror(number), path)
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(safeio.os, "open", refuse)
    target = tmp_path / "out.csv"
    with pytest.raises(OutputError, match=rf"out\.csv: cannot write: {words}"):
        with open_output(target):
            pass
    assert not target.exists()


def test_disk_full_at_fsync_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "out.csv"
    target.write_text("old\n")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(safeio.os, "fsync", full)
    with pytest.raises(OutputError, match=r"out\.csv: cannot write: No space left on device$"):
        with open_output(target) as out:
            out.write("new\n")
    assert target.read_text() == "old\n" and leftovers(tmp_path) == []


# ---------------------------------------------------------------------------- stdout
def run_child(code: str, **kwargs) -> subprocess.CompletedProcess:
    kwargs.setdefault("capture_output", "stdout" not in kwargs)
    return subprocess.run([PYTHON, "-c", textwrap.dedent(code)], timeout=120, **kwargs)


def test_stdout_text_and_binary_are_written_and_not_closed():
    child = run_child("""
        import sys
        from granudisp.safeio import open_output
        with open_output("-") as out:
            out.write("text\\n")
        with open_output(None, "wb") as out:
            out.write(b"bytes\\n")
        print("still open")
    """)
    assert child.returncode == 0, child.stderr
    assert child.stdout == b"text\nbytes\nstill open\n"


def test_closed_stdout_pipe_is_one_output_error(tmp_path):
    """After EPIPE standard output is pointed at a null device so that the interpreter's last
    flush prints no second error; here that "device" is a file in tmp_path."""
    sink = tmp_path / "sink"
    sink.write_text("")
    code = textwrap.dedent(f"""
        import sys
        from granudisp import safeio
        from granudisp.safeio import open_output, OutputError
        safeio.NULL_DEVICE = {str(sink)!r}
        try:
            with open_output("-") as out:
                for _ in range(10_000):
                    out.write("x" * 1000 + "\\n")
        except OutputError as error:
            assert error.broken_pipe
            print(f"error: {{error}}", file=sys.stderr)
            sys.exit(2)
    """)
    child = subprocess.Popen([PYTHON, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    child.stdout.close()  # the reader goes away before the writer starts
    stderr = child.stderr.read().decode()
    assert child.wait(timeout=120) == 2
    assert stderr == "error: <stdout>: cannot write: the reader closed the pipe (Broken pipe)\n"


def test_closed_stdout_descriptor_is_one_output_error():
    child = subprocess.run([PYTHON, "-c", textwrap.dedent("""
        import sys
        from granudisp.safeio import open_output, OutputError
        try:
            with open_output("-") as out:
                out.write("x")
        except OutputError as error:
            print(f"error: {error}", file=sys.stderr)
            sys.exit(2)
    """)], stderr=subprocess.PIPE, preexec_fn=lambda: os.close(1), timeout=120)
    assert child.returncode == 2
    assert child.stderr.decode() == "error: <stdout>: cannot write: standard output is closed\n"


def test_stdout_on_a_full_device_is_one_output_error(tmp_path):
    full = tmp_path / "full"
    make_device(full, 1, 7)
    with open(full, "wb") as device:
        child = run_child("""
            import sys
            from granudisp.safeio import open_output, OutputError
            try:
                with open_output("-") as out:
                    out.write("x" * 100_000)
            except OutputError as error:
                print(f"error: {error}", file=sys.stderr)
                sys.exit(2)
        """, stdout=device, stderr=subprocess.PIPE)
    assert child.returncode == 2
    assert child.stderr.decode() == "error: <stdout>: cannot write: No space left on device\n"


# ------------------------------------------------------------------- signals, processes
SLOW_WRITER = """
import sys, time
from granudisp.safeio import open_output
with open_output(sys.argv[1]) as out:
    out.write("new content that must never be seen half written\\n" * 1000)
    out.flush()
    print("ready", flush=True)
    while True:
        out.write("more\\n")
        time.sleep(0.01)
"""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_during_a_write_keeps_the_old_file_and_removes_the_temporary(tmp_path, signum):
    """The issue's case: SIGTERM during a write (8 of 8 runs truncated the old file before).
    Eight writers at once, each killed after it has written and flushed part of the new file."""
    runs = 8
    targets = [tmp_path / f"out{i}.csv" for i in range(runs)]
    for target in targets:
        target.write_text("old\n")
    writers = [subprocess.Popen([PYTHON, "-c", SLOW_WRITER, str(t)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
               for t in targets]
    for writer in writers:
        assert writer.stdout.readline() == b"ready\n", writer.stderr.read()
        writer.send_signal(signum)
    for writer, target in zip(writers, targets):
        # Died of the signal (status 128 + signum in a shell): SIGTERM by the default action,
        # SIGINT through Python's KeyboardInterrupt, which ends the process the same way.
        assert writer.wait(timeout=120) == -signum
        writer.stdout.close(), writer.stderr.close()
        assert target.read_text() == "old\n"
    assert leftovers(tmp_path) == []


WHOLE_WRITER = """
import sys
from granudisp.safeio import open_output
letter = sys.argv[2]
print("ready", flush=True)
sys.stdin.readline()
for _ in range(20):
    with open_output(sys.argv[1]) as out:
        for _ in range(200):
            out.write(letter * 1000 + "\\n")
"""


class Stop(Exception):
    pass


def test_signal_runs_the_previous_python_handler_after_removing_the_temporary(tmp_path):
    """An application's own SIGTERM handler still runs (after the cleanup) and is put back."""
    def handler(signum, frame):
        raise Stop

    target = tmp_path / "out.csv"
    target.write_text("old\n")
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        with pytest.raises(Stop):
            with open_output(target) as out:
                out.write("new\n")
                signal.raise_signal(signal.SIGTERM)
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert target.read_text() == "old\n" and leftovers(tmp_path) == []


def test_ignored_signal_stays_ignored(tmp_path):
    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with open_output(tmp_path / "out.csv") as out:
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN  # nohup-style: not ours to undo
            out.write("x")
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_writing_from_another_thread_installs_no_handlers(tmp_path):
    seen = []

    def write():
        with open_output(tmp_path / "out.csv") as out:
            seen.append(signal.getsignal(signal.SIGTERM))
            out.write("x")

    before = signal.getsignal(signal.SIGTERM)
    thread = threading.Thread(target=write)
    thread.start()
    thread.join(timeout=60)
    assert seen == [before] and (tmp_path / "out.csv").read_text() == "x"


def test_two_concurrent_writers_never_mix(tmp_path):
    """Two processes write 20 whole files each to one target, released at the same moment;
    whatever moment the target is read, it is one writer's whole file."""
    target = tmp_path / "out.txt"
    target.write_text("A" * 1000 + "\n")
    writers = [subprocess.Popen([PYTHON, "-c", WHOLE_WRITER, str(target), letter], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE) for letter in "AB"]
    for writer in writers:
        assert writer.stdout.readline() == b"ready\n"
    for writer in writers:
        writer.stdin.write(b"go\n"), writer.stdin.flush()
    whole = {"initial": "A" * 1000 + "\n", "A": ("A" * 1000 + "\n") * 200, "B": ("B" * 1000 + "\n") * 200}
    while any(w.poll() is None for w in writers):
        assert target.read_text() in whole.values()
    for writer in writers:
        assert writer.wait(timeout=120) == 0
        writer.stdin.close(), writer.stdout.close()
    assert target.read_text() in (whole["A"], whole["B"])
    assert leftovers(tmp_path) == []


def dead_pid() -> int:
    child = subprocess.Popen([PYTHON, "-c", "pass"])
    child.wait()
    return child.pid


def test_stale_temporaries_of_dead_writers_are_removed_and_nothing_else(tmp_path):
    target = tmp_path / "out.csv"
    dead = dead_pid()
    stale = tmp_path / f".out.csv.granudisp-{dead}-0123abcd.part"
    live = tmp_path / f".out.csv.granudisp-{os.getpid()}-0123abcd.part"  # a live writer's file
    lookalikes = [tmp_path / name for name in (
        f".out.csv.granudisp-{dead}-xyz.part",  # not our random part
        f".other.csv.granudisp-{dead}-0123abcd.part",  # another target's
        f"out.csv.granudisp-{dead}-0123abcd.part",  # not hidden
        "out.csv.part")]
    for path in [stale, live, *lookalikes]:
        path.write_text("partial")
    with open_output(target) as out:
        out.write("x")
    assert not stale.exists()
    assert live.exists() and all(path.exists() for path in lookalikes)
    assert safeio.remove_stale_temporaries(str(target)) == []  # the live one stays


def test_killed_writer_leaves_a_temporary_that_the_next_write_removes(tmp_path):
    """SIGKILL cannot be caught: its temporary file stays until the next write to the target."""
    target = tmp_path / "out.csv"
    target.write_text("old\n")
    writer = subprocess.Popen([PYTHON, "-c", SLOW_WRITER, str(target)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert writer.stdout.readline() == b"ready\n"
    writer.kill()
    assert writer.wait(timeout=120) == -signal.SIGKILL
    writer.stdout.close(), writer.stderr.close()
    assert len(leftovers(tmp_path)) == 1 and target.read_text() == "old\n"
    with open_output(target) as out:
        out.write("new\n")
    assert leftovers(tmp_path) == [] and target.read_text() == "new\n"
