"""One writer per run directory: a lock file held for the life of the process that writes.

A writer (``coil train``, ``imitate``, ``demo``, a sweep's run) holds ``RUN_DIR/.coil.lock``
with ``fcntl.flock`` and writes its pid, host, command and start time into it. The kernel drops
the lock when the process ends, however it ends, so a lock is never left behind by a kill: the
next writer finds the file unlocked, says whose it was ("taking over the stale lock ...") and
takes it. A second writer while the first lives is refused in one line naming the first.
Readers (``evaluate``, ``plot``, ``video``) take no lock; :func:`live_writer` tells them whether
someone writes the run now, so they can say they read an unfinished run.

The writer also holds ``flock`` on the run directory itself (its own file descriptor), so
deleting or replacing ``.coil.lock`` under a live writer lifts nothing: a second writer is
refused by the directory's lock. Both are kernel locks of this machine; on a network filesystem
(NFS, SMB) ``flock`` may be local to each client or missing, and then nothing but the pid and host
written in the lock file protects a run from a writer on another machine.

Within one process the lock is re-entrant (``coil demo`` holds it while it clears a previous
demo and while the run it starts takes it again). The file is removed when the last holder
releases it; an acquirer checks that the file it locked is still the one at the path, so removal
never lets two writers in.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from coil.errors import RunDirectoryError

LOCK_NAME = ".coil.lock"
#: How long a writer waits for a lock that a reader may be probing for an instant.
WAIT_S = 0.5

_HELD: dict[str, list[int]] = {}  # real path of the directory -> [fd, holders, directory fd]


def _key(directory: Path) -> str:
    return os.path.realpath(directory)


def _describe(info: dict[str, Any] | None) -> str:
    """``coil train (pid 123 on host box, since <started>)`` from a lock's content."""
    if not info:
        return "another coil process"
    if info.get("lock_file") == "removed":
        return f"another coil process (its {LOCK_NAME} was removed; the directory's own lock holds)"
    what = info.get("command") or "coil"
    return (
        f"{what} (pid {info.get('pid', '?')} on host {info.get('host', '?')}, since "
        f"{info.get('started', '?')})"
    )


def _read_info(fd: int) -> dict[str, Any] | None:
    try:
        raw = os.pread(fd, 4096, 0)
        info = json.loads(raw.decode()) if raw.strip() else None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return info if isinstance(info, dict) else None


def _read_info_at(path: Path) -> dict[str, Any] | None:
    """What the lock file at ``path`` says (None: no file, or nothing readable in it)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        return _read_info(fd)
    finally:
        os.close(fd)


def _directory_locked(directory: Path) -> bool:
    """Whether another process holds ``directory``'s own lock (an instant's shared probe)."""
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)  # closing drops the probe's lock
    return False


def _pid_alive(pid: Any) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def _open(path: Path, flags: int) -> int:
    """Open the lock file without following a link (a link could point anywhere)."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise RunDirectoryError(
                f"{path} is a symbolic link; coil's lock file must be a plain file (remove it)"
            ) from None
        raise


class RunLock:
    """The writer's lock of ``directory`` (created if needed); a context manager."""

    def __init__(self, directory: str | os.PathLike, command: str = "coil") -> None:
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self.command = command
        self._held = False

    def acquire(self) -> RunLock:
        """Take the lock or raise :class:`RunDirectoryError` naming the live writer."""
        if self._held:
            return self
        key = _key(self.directory)
        if key in _HELD:  # this process holds it already
            _HELD[key][1] += 1
            self._held = True
            return self
        self.directory.mkdir(parents=True, exist_ok=True)
        held_dir = self._lock_directory()
        try:
            fd, previous = self._take_file()
        except BaseException:
            if held_dir is not None:
                os.close(held_dir)
            raise
        if previous:
            print(
                f"coil: taking over the stale lock of {self.directory}: its writer "
                f"{_describe(previous)} is gone",
                file=sys.stderr,
            )
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": self.command,
            "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        _HELD[key] = [fd, 1, -1 if held_dir is None else held_dir]
        self._held = True
        return self

    def _lock_directory(self) -> int | None:
        """``flock`` the directory's own descriptor (None where the filesystem has no locks):
        a writer that deleted or replaced the lock file still finds the directory locked."""
        fd = os.open(self.directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        deadline = time.monotonic() + WAIT_S
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return fd
            except BlockingIOError:
                if time.monotonic() > deadline:
                    os.close(fd)
                    info = _read_info_at(self.path) or {"lock_file": "removed"}
                    raise RunDirectoryError(
                        f"{self.directory} is in use: {_describe(info)} is writing there (it "
                        "holds the directory's lock); one writer per run directory (wait for it "
                        "to end, or stop it)"
                    ) from None
                time.sleep(0.05)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EBADF):
                    raise
                return None

    def _take_file(self) -> tuple[int, dict[str, Any] | None]:
        """The lock file, open and locked, and what a previous, dead writer left in it."""
        for _ in range(10):
            fd = _open(self.path, os.O_RDWR | os.O_CREAT)
            try:
                previous = self._lock(fd)
                if self._same_file(fd):
                    return fd, previous
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)  # removed or replaced by its last holder meanwhile: try again
        raise RunDirectoryError(f"{self.path}: could not take the lock (it keeps changing)")

    def _lock(self, fd: int) -> dict[str, Any] | None:
        """flock ``fd`` (waiting :data:`WAIT_S` for a reader's probe); returns what a previous,
        dead writer left in the file."""
        deadline = time.monotonic() + WAIT_S
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise RunDirectoryError(
                        f"{self.directory} is in use: {_describe(_read_info(fd))} is writing "
                        "there; one writer per run directory (wait for it to end, or stop it)"
                    ) from None
                time.sleep(0.05)
            except OSError as exc:  # a filesystem without locks: judge by the pid it names
                if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                    raise
                info = _read_info(fd)
                here = info and info.get("host") == socket.gethostname()
                if info and (not here or _pid_alive(info.get("pid"))):
                    raise RunDirectoryError(
                        f"{self.directory} is in use: {_describe(info)} is writing there (this "
                        f"filesystem has no locks; remove {self.path} if that process is gone)"
                    ) from None
                break
        return _read_info(fd)

    def _same_file(self, fd: int) -> bool:
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            return False
        mine = os.fstat(fd)
        return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)

    def release(self) -> None:
        """Give the lock back; the last holder in this process removes the file."""
        if not self._held:
            return
        self._held = False
        key = _key(self.directory)
        entry = _HELD.get(key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] > 0:
            return
        del _HELD[key]
        try:
            if self._same_file(entry[0]):
                os.unlink(self.path)  # while still locked: a waiting acquirer sees it gone
        except OSError:
            pass
        os.close(entry[0])
        if entry[2] >= 0:
            os.close(entry[2])  # the directory's lock goes with its descriptor

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def live_writer(directory: str | os.PathLike) -> dict[str, Any] | None:
    """Who writes ``directory`` now (``pid``, ``host``, ``command``, ``started``), or ``None``.

    Takes no lock for longer than an instant and creates nothing (a read-only run directory is
    fine). This process's own lock counts as live."""
    directory = Path(directory)
    key = _key(directory)
    if key in _HELD:
        return _read_info(_HELD[key][0]) or {"pid": os.getpid()}
    path = directory / LOCK_NAME
    if _directory_locked(directory):  # its lock file may be gone: the directory's lock is not
        return _read_info_at(path) or {"lock_file": "removed"}
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_info(fd) or {}
        except OSError:
            info = _read_info(fd)
            if info and info.get("host") == socket.gethostname():
                return info if _pid_alive(info.get("pid")) else None
            return info
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def refuse_if_live(directory: str | os.PathLike, what: str) -> None:
    """Refuse to ``what`` (``"resume it"``, ``"replace it"``) while another process writes
    ``directory``: the early, one-line answer (the lock itself is taken later)."""
    info = live_writer(directory)
    if info is not None and info.get("pid") != os.getpid():
        raise RunDirectoryError(
            f"{directory} is in use: {_describe(info)} is writing there; not going to {what} "
            "(one writer per run directory: wait for it to end, or stop it)"
        )


def unfinished_note(directory: str | os.PathLike, finished: bool) -> str | None:
    """What a reader says about a run it reads before it finished, or ``None``."""
    if finished:
        return None
    info = live_writer(directory)
    if info is not None:
        return f"{directory} is unfinished: {_describe(info)} is still writing it"
    return (
        f"{directory} is unfinished (no summary.json; interrupted? coil train --resume "
        f"{directory} continues it)"
    )
