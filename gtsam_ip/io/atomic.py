"""Atomic output: stage beside the destination, swap it in only on success.

The output (a file or a folder) is written at ``.NAME.gtsam-ip-staging-<pid>-<random>/NAME``
beside the destination ``NAME``; on any exception, SIGINT or SIGTERM (the CLI turns both into
:class:`KeyboardInterrupt`) the staging folder is removed and the destination is untouched.
When the new output is complete it is moved in with one atomic step:

- no destination yet: ``renameat2(RENAME_NOREPLACE)``, which refuses to clobber a
  destination created meanwhile by someone else (an error unless ``overwrite``);
- an existing destination (``overwrite``): ``renameat2(RENAME_EXCHANGE)`` swaps the two names
  in one step, so the destination holds the complete old output, then the complete new one,
  and is never missing, even after ``kill -9``. The old output, now at the staging name, is
  removed with the staging folder.

Fallback where the kernel, libc or filesystem has no ``renameat2`` flags (EINVAL, ENOSYS or
EOPNOTSUPP: some overlay, FUSE and NFS mounts, non-Linux systems): a file, or a link, is
replaced with one ``rename(2)``, which is atomic as well; a folder destination, or a file
replaced by a folder, needs two renames. The old output is then moved aside into the staging
folder (``NAME.old-output``), the new one moved in, and a warning says so. Killed between the two
renames, the destination is missing but the complete old output is kept in the staging folder,
and the next write to the same destination puts it back (with a warning) before anything else.

Staging folders of processes that no longer run (killed with ``kill -9``, power loss) are
removed, with one warning naming them, at the start of the next write to the same destination;
those of live processes are left alone. The pid check needs the same host and pid namespace.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import functools
import logging
import os
import re
import shutil
import stat
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from gtsam_ip.errors import OutputError

log = logging.getLogger(__name__)

#: Staging folders are named ``.NAME`` + STAGING_MARK + ``<pid>-<random>``.
STAGING_MARK = ".gtsam-ip-staging-"
#: Fallback scheme only: the old output waits at ``<staging>/NAME`` + OLD_ASIDE_SUFFIX while
#: the new one is moved in.
OLD_ASIDE_SUFFIX = ".old-output"
#: Test hook, never set in normal use: ``POINT=MARKER`` makes :func:`atomic_output` create the
#: file MARKER at POINT and sleep there (60 s), so that a test can kill the process in the
#: window. POINT: ``staged`` (new output complete, not swapped in yet), ``swapped`` (just
#: after the exchange, old output at the staging name), ``moved-aside`` (fallback scheme:
#: old output moved aside, new one not moved in yet).
TEST_HOOK_ENV = "GTSAM_IP_TEST_HOOK_ATOMIC_PAUSE"

_AT_FDCWD = -100
_RENAME_NOREPLACE = 1
_RENAME_EXCHANGE = 2
#: errno values meaning "this kernel / filesystem cannot do it", not "it failed".
_UNSUPPORTED = frozenset({errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP})


@functools.cache
def _libc_renameat2():
    if sys.platform != "linux":
        return None
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2  # glibc >= 2.28, musl
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


def _renameat2(src: Path, dst: Path, flags: int) -> None:
    """``renameat2(2)``; raises OSError (ENOSYS where libc does not have it)."""
    fn = _libc_renameat2()
    if fn is None:
        raise OSError(errno.ENOSYS, "renameat2 is not available", str(src), None, str(dst))
    if fn(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), flags) != 0:
        err = ctypes.get_errno()
        raise OSError(err, os.strerror(err), str(src), None, str(dst))


def _test_hook(point: str) -> None:
    """See :data:`TEST_HOOK_ENV`; does nothing unless that variable names ``point``."""
    spec = os.environ.get(TEST_HOOK_ENV)
    if not spec:
        return
    want, _, marker = spec.partition("=")
    if want == point:
        Path(marker).touch()
        time.sleep(60)


def _is_dir(path: Path) -> bool:
    """A real folder (not a link to one)."""
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def _move_in(new: Path, dst: Path, staging: Path, overwrite: bool) -> None:
    """Move the complete output ``new`` to ``dst`` (see the module docstring)."""
    if not overwrite or not os.path.lexists(dst):
        try:
            _renameat2(new, dst, _RENAME_NOREPLACE)
            return
        except OSError as exc:
            if exc.errno not in _UNSUPPORTED | {errno.EEXIST}:
                raise
            appeared = exc.errno == errno.EEXIST or os.path.lexists(dst)
            if appeared and not overwrite:
                raise OutputError(
                    f"{dst}: created by someone else while this output was written; "
                    "not replaced (pass --overwrite to replace it)"
                ) from None
            if not appeared:
                # No RENAME_NOREPLACE here: a plain rename, which a concurrent creator could race.
                os.replace(new, dst)
                return
    try:
        _renameat2(new, dst, _RENAME_EXCHANGE)
    except OSError as exc:
        if exc.errno not in _UNSUPPORTED:
            raise
        _move_in_without_exchange(new, dst, staging, exc)
        return
    _test_hook("swapped")


def _move_in_without_exchange(new: Path, dst: Path, staging: Path, why: OSError) -> None:
    if not _is_dir(new) and not _is_dir(dst):
        os.replace(new, dst)  # one rename(2) replaces a file or a link atomically
        return
    aside = _aside(staging, dst)
    log.warning(
        "%s: this filesystem cannot swap two names in one step (%s); replacing it with two "
        "renames: the old output is moved aside to %s, then the new one moved in (if this is "
        "interrupted in between, the next write to %s puts the old output back)",
        dst,
        why.strerror or why,
        aside,
        dst,
    )
    os.rename(dst, aside)
    _test_hook("moved-aside")
    os.rename(new, dst)  # on failure, _remove_staging puts the old output back


def _aside(staging: Path, dst: Path) -> Path:
    return staging / (dst.name + OLD_ASIDE_SUFFIX)


def _restore_old_output(staging: Path, dst: Path) -> bool:
    """Fallback scheme: put an old output moved aside in ``staging`` back to a missing ``dst``.

    Returns False when it could not (then ``staging`` must be kept: it holds the output).
    """
    aside = _aside(staging, dst)
    if not os.path.lexists(aside) or os.path.lexists(dst):
        return True
    try:
        os.rename(aside, dst)
    except OSError as exc:
        log.error(
            "%s: missing; the old output is kept at %s (cannot move it back: %s)",
            dst,
            aside,
            exc.strerror or exc,
        )
        return False
    log.warning("%s: restored the old output from %s", dst, aside)
    return True


def _remove_staging(staging: Path, dst: Path) -> None:
    if _restore_old_output(staging, dst):
        shutil.rmtree(staging, ignore_errors=True)


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's live process
    except OverflowError:
        return False
    return True


def staging_folders(dst: str | Path) -> list[tuple[Path, int]]:
    """The staging folders beside ``dst`` that belong to ``dst``, with their owner's pid."""
    dst = Path(dst)
    parent = dst.parent if str(dst.parent) else Path(".")
    pattern = re.compile(re.escape(f".{dst.name}{STAGING_MARK}") + r"(\d+)-\w+")
    try:
        names = sorted(os.listdir(parent))
    except OSError:
        return []
    return [(parent / n, int(m.group(1))) for n in names if (m := pattern.fullmatch(n))]


def remove_stale_staging(dst: str | Path) -> list[Path]:
    """Remove the staging folders of ``dst`` left by processes that no longer run.

    An old output that the fallback scheme moved aside is put back first if ``dst`` is
    missing. Logs one warning naming the folders removed; returns them.
    """
    dst = Path(dst)
    removed = []
    for staging, pid in staging_folders(dst):
        if _pid_alive(pid) or not _restore_old_output(staging, dst):
            continue
        shutil.rmtree(staging, ignore_errors=True)
        if not os.path.lexists(staging):
            removed.append(staging)
    if removed:
        log.warning(
            "%s: removed stale staging folder%s %s of an earlier interrupted run",
            dst,
            "s" if len(removed) > 1 else "",
            ", ".join(str(p) for p in removed),
        )
    return removed


@contextlib.contextmanager
def atomic_output(dst: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``dst``; on success it replaces ``dst`` atomically.

    The temporary path does not exist yet, so the body may create a file or a folder there
    (rosbags writers refuse existing paths); its name is ``dst``'s. On any exception
    (KeyboardInterrupt too) the temporary output is removed and ``dst`` is left untouched.
    Stale staging folders of earlier killed runs are removed first. See the module docstring.
    """
    dst = Path(dst)
    parent = dst.parent if str(dst.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{dst}: the folder {parent} does not exist")
    remove_stale_staging(dst)
    if os.path.lexists(dst) and not overwrite:
        raise OutputError(f"{dst}: already exists (pass --overwrite to replace it)")
    try:
        prefix = f".{dst.name}{STAGING_MARK}{os.getpid()}-"
        staging = Path(tempfile.mkdtemp(prefix=prefix, dir=parent))
    except OSError as exc:
        raise OutputError(f"{dst}: cannot write in {parent} ({exc.strerror or exc})") from None
    new = staging / dst.name
    try:
        yield new
        if not os.path.lexists(new):
            raise OutputError(f"{dst}: the writer produced nothing")
        _test_hook("staged")
        try:
            _move_in(new, dst, staging, overwrite)
        except OSError as exc:
            raise OutputError(f"{dst}: cannot move the output in ({exc.strerror or exc})") from None
    finally:
        _remove_staging(staging, dst)


def write_text_atomic(dst: str | Path, text: str) -> None:
    """Write a small text file atomically (replacing any existing file)."""
    with atomic_output(dst, overwrite=True) as tmp:
        tmp.write_text(text)
