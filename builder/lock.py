"""One build at a time per dataset folder: a lock file beside it that names its holder.

``OUT/assembly2d/.<tag>.lock`` sits next to the dataset folder ``<tag>`` (outside
it, so it is never in MANIFEST). It is held with ``flock``: the kernel releases it
when its holder dies however it dies, so a lock file left by a dead process (its
PID and host still written in it) is simply taken over by the next build, and a
PID reused by an unrelated process does not block anyone. While held, the file
says who holds it (PID, host, start time) for the one-line refusal a second build
gets. On file systems without ``flock`` the build goes on unlocked and says so.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from pathlib import Path

from builder.errors import ConfigError


def lock_path(folder: str | os.PathLike) -> Path:
    folder = Path(folder)
    return folder.parent / f".{folder.name}.lock"


def _holder(fd: int) -> str:
    try:
        doc = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        return f"pid {doc['pid']} on {doc['host']} since {doc['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "holder not yet written"


@contextlib.contextmanager
def hold(folder: str | os.PathLike) -> Iterator[Path | None]:
    """Hold the lock of dataset folder ``folder`` for the ``with`` block.

    Raises
    ------
    ConfigError
        When another process holds it: one line naming the folder and the holder.
    """
    folder = Path(folder)
    path = lock_path(folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise ConfigError(
                f"{folder}: another build is writing it ({holder}; lock {path}); "
                "wait for it to end or use another --out"
            ) from None
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
                raise
            print(
                f"warning: {path}: file system has no locks ({exc}); building unlocked",
                file=sys.stderr,
            )
            yield None
            return
        # a holder that just finished unlinks the file: lock the file now at that path
        try:
            current = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            current = False
        if current:
            break
        os.close(fd)
    since = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    doc = {"pid": os.getpid(), "host": socket.gethostname(), "since": since}
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps(doc).encode(), 0)
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)  # before the release, so no one locks a dead inode
        os.close(fd)
