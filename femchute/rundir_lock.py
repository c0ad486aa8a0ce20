"""One writer per run directory: an exclusive ``flock`` on the directory itself, with the
holder's pid and host in ``DIR/run.lock`` (docs/outputs.md).

``femchute run`` (and ``--resume``, and the FD reference) holds the lock from before it looks
at the directory until its last file is written; a second writer is refused with a one-line
:class:`RunDirectoryBusy` naming the holder's pid.  The lock is taken on the directory (an
``O_DIRECTORY`` descriptor), not on a file in it, so removing ``run.lock`` does not release
it.  The kernel releases a ``flock`` when its process dies (even by kill -9), so a
``run.lock`` left by a dead process is *stale*: the next writer takes over and says so in the
log.  ``run.lock`` is informative only: it is written through a temporary file and renamed
(a symbolic link planted under that name is replaced, never followed) and read without
following links.

    with RunLock(directory):
        ...                      # write the run directory
"""
from __future__ import annotations

import errno
import fcntl
import logging
import os
import socket
import stat
from pathlib import Path

from .rundir import LOCK_FILE, RunDirectoryError, atomic_write

__all__ = ["RunLock", "RunDirectoryBusy", "LOCK_NAME", "read_regular"]

log = logging.getLogger(__name__)

#: the file naming the holder of a run directory's lock
LOCK_NAME = LOCK_FILE


class RunDirectoryBusy(RunDirectoryError):
    """Another process holds the run directory's lock (the message names its pid)."""


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def read_regular(path: str | Path, limit: int) -> bytes | None:
    """At most ``limit`` bytes of ``path`` if it is a regular file (not a link, a FIFO or a
    device: opened with ``O_NOFOLLOW | O_NONBLOCK``), else None."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return None
        return os.pread(fd, limit, 0)
    except OSError:
        return None
    finally:
        os.close(fd)


def _read_holder(path: Path) -> tuple[int | None, str]:
    """(pid, host) written in a lock file; (None, "") when it holds none."""
    data = read_regular(path, 256)
    try:
        text = data.decode("utf-8", "replace").split()
        return int(text[0]), (text[1] if len(text) > 1 else "")
    except (AttributeError, ValueError, IndexError):
        return None, ""


class RunLock:
    """The exclusive lock of a run directory (see the module docstring).

    :meth:`acquire` raises :class:`RunDirectoryBusy` when another process holds it and a
    :class:`~femchute.rundir.RunDirectoryError` when the directory cannot be opened or written;
    ``stale_pid`` is the pid of a dead holder whose lock file was taken over (else None).
    ``what`` names the writer in the refusal ("femchute run", "femchute sweep")."""

    def __init__(self, directory: str | Path, name: str = LOCK_NAME,
                 what: str = "femchute run"):
        self.dir = Path(directory)
        self.path = self.dir / name
        self.what = what
        self.fd: int | None = None
        self.stale_pid: int | None = None
        self._ino: int | None = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()
        return False

    def acquire(self) -> "RunLock":
        """Take the lock (non-blocking) and write this process's pid into the lock file."""
        try:
            fd = os.open(self.dir, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        except OSError as exc:
            raise RunDirectoryError(f"{self.dir}: cannot open the output directory "
                                    f"({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RunDirectoryError(f"{self.dir}: cannot lock ({exc.strerror})") from None
            pid, host = _read_holder(self.path)
            who = "a process whose pid is not (or no longer) in its lock file"
            if pid is not None:
                here = host in ("", socket.gethostname())
                who = f"pid {pid}" + ("" if here else f" on {host}")
            raise RunDirectoryBusy(f"{self.dir} is in use by another {self.what} ({who}); "
                                   "wait for it to end or choose another --out") from None
        self.fd = fd
        try:
            self._note_stale()
            atomic_write(self.path, f"{os.getpid()} {socket.gethostname()}\n")
            self._ino = os.lstat(self.path).st_ino
        except OSError as exc:
            self.release()
            raise RunDirectoryError(f"{self.path}: cannot write the lock file "
                                    f"({exc.strerror})") from None
        return self

    def _note_stale(self) -> None:
        pid, host = _read_holder(self.path)
        if pid is None or pid == os.getpid():
            return
        self.stale_pid = pid
        state = ("not running" if host in ("", socket.gethostname()) and not _pid_alive(pid)
                 else "its lock was released")
        log.info("%s: stale lock of pid %d (%s) taken over", self.dir, pid, state)

    @property
    def held(self) -> bool:
        return self.fd is not None

    def release(self) -> None:
        """Remove the lock file (if it is still the one written) and release the lock
        (nothing if not held)."""
        if self.fd is None:
            return
        try:
            if self._ino is not None and os.lstat(self.path).st_ino == self._ino:
                os.unlink(self.path)
        except OSError:
            pass
        finally:
            os.close(self.fd)
            self.fd = None
            self._ino = None
