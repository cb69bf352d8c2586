"""Run-directory safety: one trainer per directory, atomic writes, no temporary files left behind.

* :func:`lock` takes an exclusive, non-blocking ``fcntl.flock`` on ``<run-dir>/.lock`` before a
  trainer writes anything; a second trainer (fresh or ``--resume``) gets a one-line
  :class:`RMAError` naming the directory and the holder's pid.  The OS drops the lock when the
  holder exits, however it exits, so a lock is never stale.
* :func:`atomic_write` writes through a temporary file unique to the process
  (``.<name>.tmp<pid>-<random>``) and ``os.replace``; the temporary file is removed on any error.
* :func:`remove_stale_tmp` removes the temporary files of writers that died (``kill -9``, power
  loss) -- called under the lock when a trainer starts.
* Nothing is written through a symlink: the lock is created with ``O_EXCL`` or opened with
  ``O_NOFOLLOW`` (a symlinked or hard-linked ``.lock`` is refused), :func:`refuse_links` rejects a
  run dir whose files (``RUN_FILES``, ``checkpoints/*``, ``tb/*``) are links, and
  :func:`atomic_write` and :func:`open_nofollow` refuse one.
* :func:`check_not_foreign` refuses a ``--run-dir`` that holds files no run writes, before
  anything is created, deleted or overwritten there.
* :func:`strict_json` is the JSON every rma file holds: NaN and inf become ``null``.
"""

from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import re
import stat
import tempfile
from collections.abc import Callable

from rma.errors import RMAError

LOCK_NAME = ".lock"
RUN_FILES = (LOCK_NAME, "config.yaml", "config.json", "metrics.csv", "tb", "checkpoints")  # all a run writes
_UMASK = os.umask(0o022)
os.umask(_UMASK)  # the process's umask (read by setting it back): written files get the usual permissions
_TMP = re.compile(r"^\..+\.tmp(\d+)(-.*)?$")  # .<name>.tmp<pid>[-<random>], as atomic_write names them


class RunDirLock:
    """An exclusive lock on a run directory, held until :meth:`release` or the end of the process."""

    def __init__(self, run_dir: str, fd: int):
        self.run_dir, self._fd = run_dir, fd

    def release(self) -> None:
        """Drop the lock (closing the file releases the ``flock``)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _open_lock(path: str) -> int:
    """Create ``path`` exclusively, or open the existing one without following a link (never a FIFO's wait)."""
    flags = os.O_RDWR | os.O_CLOEXEC | os.O_NOFOLLOW | os.O_NONBLOCK
    try:
        return os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o644)  # O_EXCL: a link (even dangling) is EEXIST
    except FileExistsError:
        return os.open(path, flags)  # no O_CREAT, no truncation: the holder's pid stays readable


def lock(run_dir: str) -> RunDirLock:
    """Create ``run_dir`` if needed and lock it for this process, or raise a one-line :class:`RMAError`.

    A ``.lock`` that is a symlink, a hard link to another file or not a regular file is refused
    (never opened through, never truncated).
    """
    path = os.path.join(run_dir, LOCK_NAME)
    try:
        os.makedirs(run_dir, exist_ok=True)
        fd = _open_lock(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise RMAError(f"run dir {run_dir}: {LOCK_NAME} is a symlink; refusing to follow it "
                           f"(remove it if the directory is yours)") from None
        raise RMAError(f"run dir {run_dir}: cannot create {LOCK_NAME} ({exc.strerror or exc}); "
                       f"is the directory writable?") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
        os.close(fd)
        what = "not a regular file" if not stat.S_ISREG(info.st_mode) else "a hard link to another file"
        raise RMAError(f"run dir {run_dir}: {LOCK_NAME} is {what}; refusing to use it "
                       f"(remove it if the directory is yours)")
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = "".join(c for c in os.pread(fd, 32, 0).decode("ascii", "replace") if c.isdigit()) or "unknown"
        os.close(fd)
        raise RMAError(f"run dir {run_dir}: in use by another trainer (pid {holder}); wait for it to "
                       f"finish or choose another --run-dir") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return RunDirLock(run_dir, fd)


def _is_run_file(name: str) -> bool:
    """A name a run writes: one of ``RUN_FILES`` or an :func:`atomic_write` temporary file of one."""
    match = _TMP.match(name)
    return name in RUN_FILES or bool(match and name[1:name.rindex(".tmp")] in RUN_FILES)


def check_not_foreign(run_dir: str) -> None:
    """Refuse (one line) a ``run_dir`` that exists and holds a file no run writes; create, delete nothing."""
    try:
        names = sorted(os.listdir(run_dir))
    except FileNotFoundError:
        return
    except NotADirectoryError:
        raise RMAError(f"--run-dir {run_dir}: not a directory") from None
    except OSError as exc:
        raise RMAError(f"--run-dir {run_dir}: cannot list it ({exc.strerror or exc})") from None
    foreign = [n for n in names if not _is_run_file(n)]
    if foreign:
        raise RMAError(f"--run-dir {run_dir}: holds files no rma run writes ({ascii(foreign[0])[:80]}"
                       f"{f' and {len(foreign) - 1} more' if len(foreign) > 1 else ''}); choose a new or "
                       f"empty directory")


def refuse_links(run_dir: str) -> None:
    """Refuse (one line) a run dir whose run files, checkpoints or TensorBoard files are symlinks."""
    paths = [os.path.join(run_dir, n) for n in RUN_FILES]
    for sub in ("checkpoints", "tb"):
        folder = os.path.join(run_dir, sub)
        if os.path.isdir(folder) and not os.path.islink(folder):
            paths += [os.path.join(folder, n) for n in sorted(os.listdir(folder))]
    for path in paths:
        if os.path.islink(path):
            raise RMAError(f"run dir {run_dir}: {os.path.relpath(path, run_dir)} is a symlink; a run writes "
                           f"nothing through one (remove it)")


def open_nofollow(path: str, mode: str = "r", **kwargs):
    """``open(path, mode)`` that refuses (one line) a symlink at ``path``; modes ``r``, ``a``, ``w`` (text)."""
    flags = {"r": os.O_RDONLY, "a": os.O_WRONLY | os.O_APPEND | os.O_CREAT,
             "w": os.O_WRONLY | os.O_TRUNC | os.O_CREAT}[mode]
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise RMAError(f"{path}: is a symlink; refusing to follow it") from None
        raise RMAError(f"{path}: cannot open ({exc.strerror or exc})") from None
    return os.fdopen(fd, mode, **kwargs)


def atomic_write(path: str, write: Callable, mode: str = "wb") -> None:
    """Write ``path`` all or nothing: ``write(file)`` fills a unique temporary file, then ``os.replace``.

    On any error the temporary file is removed and ``path`` keeps its old content; an ``OSError``
    (disk full, read-only directory) becomes a one-line :class:`RMAError` naming ``path``.  A symlink
    at ``path`` is refused, not replaced.
    """
    folder = os.path.dirname(os.path.abspath(path))
    tmp = ""
    if os.path.islink(path):
        raise RMAError(f"{path}: is a symlink; refusing to replace it (remove it, or write elsewhere)")
    try:
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{os.path.basename(path)}.tmp{os.getpid()}-")
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; a plain open() would give 0666 - umask
        with os.fdopen(fd, mode) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        tmp = ""
    except OSError as exc:
        raise RMAError(f"{path}: cannot write ({exc.strerror or exc}); the previous version is intact") from None
    finally:
        if tmp:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass


def strict_json(value, indent: int | None = 2) -> tuple[str, list[str]]:
    """``value`` as strict JSON text (what jq and ``JSON.parse`` read): NaN and +-inf become ``null``.

    Returns the text and the paths (``fall_rate``, ``reward_terms.x``) of the values replaced, for a note.
    """
    replaced: list[str] = []

    def clean(v, path: str):
        if isinstance(v, float) and not math.isfinite(v):
            replaced.append(path or "(top level)")
            return None
        if isinstance(v, dict):
            return {k: clean(x, f"{path}.{k}" if path else str(k)) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x, f"{path}[{i}]") for i, x in enumerate(v)]
        return v

    return json.dumps(clean(value, ""), indent=indent, allow_nan=False), replaced


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def remove_stale_tmp(*folders: str) -> list[str]:
    """Remove the :func:`atomic_write` temporary files of dead processes in ``folders``; returns their paths."""
    removed = []
    for folder in folders:
        try:
            names = os.listdir(folder)
        except FileNotFoundError:
            continue
        for name in names:
            match = _TMP.match(name)
            path = os.path.join(folder, name)
            if match and int(match.group(1)) != os.getpid() and not _alive(int(match.group(1))) \
                    and os.path.isfile(path) and not os.path.islink(path):
                try:
                    os.unlink(path)
                except OSError:  # not ours to remove (permissions): leave it
                    continue
                removed.append(path)
    return removed
