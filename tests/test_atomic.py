"""Atomic outputs: nothing half-written, the old output kept until the new one is complete."""

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gtsam_ip.errors import OutputError
from gtsam_ip.io import atomic
from gtsam_ip.io.atomic import atomic_output, write_text_atomic
from gtsam_ip.paths import SEQUENCES_DIR


def test_a_failed_write_leaves_the_old_folder_and_no_staging(tmp_path):
    dst = tmp_path / "out"
    dst.mkdir()
    (dst / "old.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_output(dst, overwrite=True) as tmp:
        tmp.mkdir()
        (tmp / "new.txt").write_text("new")
        raise RuntimeError("writer failed")
    assert (dst / "old.txt").read_text() == "old" and not (dst / "new.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_overwrite_replaces_a_folder_and_a_file(tmp_path):
    dst = tmp_path / "out"
    dst.mkdir()
    (dst / "old.txt").write_text("old")
    with atomic_output(dst, overwrite=True) as tmp:
        tmp.mkdir()
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in dst.iterdir()) == ["new.txt"]
    write_text_atomic(tmp_path / "f.txt", "one")
    write_text_atomic(tmp_path / "f.txt", "two")
    assert (tmp_path / "f.txt").read_text() == "two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt", "out"]


def test_existing_output_and_unwritable_folders_are_output_errors(tmp_path):
    (tmp_path / "x").write_text("")
    with pytest.raises(OutputError, match="already exists"), atomic_output(tmp_path / "x"):
        pass
    with pytest.raises(OutputError, match="does not exist"), atomic_output(tmp_path / "a" / "b"):
        pass
    with pytest.raises(OutputError, match="cannot write in /proc"), atomic_output("/proc/x.txt"):
        pass


# --- one atomic swap, stale staging, signals (issue 9) ----------------------------------------

OLD = {f"old{i}.txt": "old" for i in range(5)}
NEW = {f"part{i}.txt": "new" for i in range(20)}
STAGING = ".out" + atomic.STAGING_MARK

# Overwrites the folder argv[1] with NEW; "no-exchange" simulates a filesystem without
# renameat2 flags. The test hook (atomic.TEST_HOOK_ENV) pauses it where a test kills it.
WRITER = """
import errno, sys
from gtsam_ip.io import atomic
if sys.argv[2] == "no-exchange":
    def unsupported(src, dst, flags):
        raise OSError(errno.EINVAL, "Invalid argument")
    atomic._renameat2 = unsupported
with atomic.atomic_output(sys.argv[1], overwrite=True) as tmp:
    tmp.mkdir()
    for i in range(20):
        (tmp / f"part{i}.txt").write_text("new")
"""


def contents(folder):
    return {p.name: p.read_text() for p in folder.iterdir()}


def make_folder(path, files):
    path.mkdir()
    for name, text in files.items():
        (path / name).write_text(text)


def no_staging(folder):
    return not [p for p in folder.iterdir() if atomic.STAGING_MARK in p.name]


def spy_renameat2(monkeypatch, unsupported=False):
    """Record the renameat2 flags used; ``unsupported``: fail as a filesystem without them."""
    calls, real = [], atomic._renameat2

    def spy(src, dst, flags):
        calls.append(flags)
        if unsupported:
            raise OSError(errno.EINVAL, "Invalid argument")
        real(src, dst, flags)

    monkeypatch.setattr(atomic, "_renameat2", spy)
    return calls


needs_renameat2 = pytest.mark.skipif(
    atomic._libc_renameat2() is None, reason="no renameat2 (not Linux or an old libc)"
)


@needs_renameat2
def test_overwrite_is_one_exchange_for_folders_files_and_links(tmp_path, monkeypatch):
    calls = spy_renameat2(monkeypatch)
    dst = tmp_path / "out"
    make_folder(dst, OLD)
    with atomic.atomic_output(dst, overwrite=True) as tmp:
        make_folder(tmp, NEW)
    assert contents(dst) == NEW and calls == [atomic._RENAME_EXCHANGE]
    with atomic.atomic_output(dst, overwrite=True) as tmp:  # a folder replaced by a file
        tmp.write_text("file")
    assert dst.read_text() == "file"
    with atomic.atomic_output(dst, overwrite=True) as tmp:  # and back
        make_folder(tmp, OLD)
    assert contents(dst) == OLD
    target = tmp_path / "target.txt"
    target.write_text("target")
    (tmp_path / "link").symlink_to(target)
    write_text_atomic(tmp_path / "link", "replaces the link, not its target")
    assert not (tmp_path / "link").is_symlink() and target.read_text() == "target"
    assert calls == [atomic._RENAME_EXCHANGE] * 4
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "out", "target.txt"]


@needs_renameat2
def test_a_new_destination_never_clobbers_one_created_meanwhile(tmp_path, monkeypatch):
    calls = spy_renameat2(monkeypatch)
    dst = tmp_path / "out"
    with pytest.raises(OutputError, match="created by someone else"):
        with atomic.atomic_output(dst) as tmp:
            make_folder(tmp, NEW)
            make_folder(dst, OLD)  # a concurrent writer
    assert contents(dst) == OLD and calls == [atomic._RENAME_NOREPLACE]
    assert no_staging(tmp_path)
    dst2 = tmp_path / "out2"
    with atomic.atomic_output(dst2, overwrite=True) as tmp:
        make_folder(tmp, NEW)
        make_folder(dst2, OLD)
    assert contents(dst2) == NEW and no_staging(tmp_path)
    assert calls[1:] == [atomic._RENAME_EXCHANGE]  # --overwrite: replaced, in one step


def test_without_exchange_files_stay_atomic_and_folders_warn(tmp_path, monkeypatch, caplog):
    spy_renameat2(monkeypatch, unsupported=True)
    write_text_atomic(tmp_path / "f.txt", "one")
    write_text_atomic(tmp_path / "f.txt", "two")  # one rename(2): no warning needed
    assert (tmp_path / "f.txt").read_text() == "two" and not caplog.records
    dst = tmp_path / "out"
    make_folder(dst, OLD)
    with atomic.atomic_output(dst, overwrite=True) as tmp:
        make_folder(tmp, NEW)
    assert contents(dst) == NEW and no_staging(tmp_path)
    (warning,) = caplog.records
    assert warning.levelname == "WARNING" and "cannot swap two names in one step" in warning.message
    assert "Invalid argument" in warning.message and "puts the old output back" in warning.message


def test_without_exchange_an_interrupt_between_the_renames_puts_the_old_back(tmp_path, monkeypatch):
    spy_renameat2(monkeypatch, unsupported=True)

    def interrupt(point):
        if point == "moved-aside":
            assert not dst.exists()  # the window the fallback cannot avoid
            raise KeyboardInterrupt

    monkeypatch.setattr(atomic, "_test_hook", interrupt)
    dst = tmp_path / "out"
    make_folder(dst, OLD)
    with pytest.raises(KeyboardInterrupt), atomic.atomic_output(dst, overwrite=True) as tmp:
        make_folder(tmp, NEW)
    assert contents(dst) == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_stale_staging_of_dead_processes_is_removed_and_of_live_ones_kept(tmp_path, caplog):
    dead_pid = int(Path("/proc/sys/kernel/pid_max").read_text()) + 1  # never a live pid
    dead = tmp_path / f"{STAGING}{dead_pid}-abc_12"
    live = tmp_path / f"{STAGING}{os.getpid()}-def34"
    other = tmp_path / f".other{atomic.STAGING_MARK}{dead_pid}-abc"  # another destination's
    for folder in (dead, live, other):
        make_folder(folder, {})
        make_folder(folder / "out", NEW)
    write_text_atomic(tmp_path / "out", "x")
    assert not dead.exists() and live.exists() and other.exists()
    (warning,) = caplog.records
    assert warning.message == (
        f"{tmp_path / 'out'}: removed stale staging folder {dead} of an earlier interrupted run"
    )


def wait_for(marker, proc, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not marker.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{marker} not created within {timeout} s"
        time.sleep(0.02)


@pytest.mark.parametrize(
    "scheme, point, after_kill",
    [
        pytest.param("exchange", "staged", OLD, marks=needs_renameat2),
        pytest.param("exchange", "swapped", NEW, marks=needs_renameat2),
        ("no-exchange", "staged", OLD),
        ("no-exchange", "moved-aside", None),  # missing until the next write puts it back
    ],
)
def test_kill_9_inside_the_swap_window_never_loses_the_output(
    tmp_path, caplog, scheme, point, after_kill
):
    work = tmp_path / "w"
    work.mkdir()
    dst = work / "out"
    make_folder(dst, OLD)
    marker = tmp_path / "paused"
    env = {**os.environ, atomic.TEST_HOOK_ENV: f"{point}={marker}"}
    cmd = [sys.executable, "-c", WRITER, str(dst), scheme]
    with subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        try:
            wait_for(marker, proc)
        finally:
            proc.kill()
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    (stale,) = [p for p in work.iterdir() if p.name.startswith(f"{STAGING}{proc.pid}-")]
    if after_kill is None:
        assert not os.path.lexists(dst)
    else:
        assert contents(dst) == after_kill
    # The next write to the same destination cleans up (and puts a moved-aside output back).
    with pytest.raises(OutputError, match="already exists"), atomic.atomic_output(dst):
        pass
    assert contents(dst) == (after_kill or OLD)
    assert sorted(p.name for p in work.iterdir()) == ["out"]
    messages = [r.message for r in caplog.records if r.levelname == "WARNING"]
    assert messages[-1] == (
        f"{dst}: removed stale staging folder {stale} of an earlier interrupted run"
    )
    if after_kill is None:
        assert messages == [f"{dst}: restored the old output from {stale / 'out.old-output'}"] + [
            messages[-1]
        ]


@pytest.mark.parametrize(
    "command, sig, code, line",
    [
        ("run", signal.SIGTERM, 143, "gtsam-ip run: terminated (SIGTERM)"),
        ("config", signal.SIGINT, 130, "gtsam-ip config: interrupted"),
    ],
)
def test_a_signalled_cli_cleans_up_and_keeps_the_old_output(tmp_path, command, sig, code, line):
    work = tmp_path / "w"
    work.mkdir()
    out = work / "out"
    make_folder(out, OLD)
    marker = tmp_path / "paused"
    args = {
        "run": ["run", SEQUENCES_DIR / "three_objects.mcap", "-q"],
        "config": ["config"],
    }[command]
    cmd = [sys.executable, "-m", "gtsam_ip.cli", *map(str, args), "--out", str(out)]
    env = {**os.environ, atomic.TEST_HOOK_ENV: f"staged={marker}", "OPENBLAS_NUM_THREADS": "1"}
    with subprocess.Popen(
        [*cmd, "--overwrite"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A child started with SIGINT ignored (a background job) would ignore Ctrl-C too.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    ) as proc:
        try:
            wait_for(marker, proc)
            proc.send_signal(sig)
            _, stderr = proc.communicate(timeout=60)
        finally:
            proc.kill()
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr and stderr.splitlines() == [line], stderr
    assert contents(out) == OLD
    assert sorted(p.name for p in work.iterdir()) == ["out"]
