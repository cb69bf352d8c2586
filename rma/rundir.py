"""Run-directory safety: one trainer per directory, atomic writes, no temporary files left behind.

* :func:`lock` takes an exclusive, non-blocking ``fcntl.flock`` on ``<run-dir>/.lock`` before a
  trainer writes anything; a second trainer (fresh or ``--resume``) gets a one-line
  :class:`RMAError` naming the directory and the holder's pid.  The OS drops the lock when the
  holder exits, however it exits, so a lock is never stale.
* :func:`atomic_write` writes through a temporary file unique to the process
  (``.<name>.tmp<pid>-<random>``) and ``os.replace``; the temporary file is removed on any error.
* :func:`remove_stale_tmp` removes the temporary files of writers that died (``kill -9``, power
  loss) -- called under the lock when a trainer starts.
"""

from __future__ import annotations

import fcntl
import os
import re
import tempfile
from collections.abc import Callable

from rma.errors import RMAError

LOCK_NAME = ".lock"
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


def lock(run_dir: str) -> RunDirLock:
    """Create ``run_dir`` if needed and lock it for this process, or raise a one-line :class:`RMAError`."""
    path = os.path.join(run_dir, LOCK_NAME)
    try:
        os.makedirs(run_dir, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)  # no truncation: the holder's pid
    except OSError as exc:
        raise RMAError(f"run dir {run_dir}: cannot create {LOCK_NAME} ({exc.strerror or exc}); "
                       f"is the directory writable?") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
        os.close(fd)
        raise RMAError(f"run dir {run_dir}: in use by another trainer (pid {holder}); wait for it to finish "
                       f"or choose another --run-dir") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return RunDirLock(run_dir, fd)


def atomic_write(path: str, write: Callable, mode: str = "wb") -> None:
    """Write ``path`` all or nothing: ``write(file)`` fills a unique temporary file, then ``os.replace``.

    On any error the temporary file is removed and ``path`` keeps its old content; an ``OSError``
    (disk full, read-only directory) becomes a one-line :class:`RMAError` naming ``path``.
    """
    folder = os.path.dirname(os.path.abspath(path))
    tmp = ""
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
