"""Pool workers that end when the build that started them ends.

A build killed by SIGKILL (an OOM killer, a CI timeout) runs no cleanup, and a
process pool's workers (about 0.5 GB each) would go on without it. Every local
pool worker therefore runs :func:`die_with_parent` as its initializer: on Linux
it asks the kernel to SIGKILL it when its parent dies (``prctl(PR_SET_PDEATHSIG)``
through ctypes); elsewhere a daemon thread polls the parent PID every second.
Ray's workers are Ray's to manage (best effort): the processes of a local cluster
started by ``ray.init`` share the driver's fate, as Ray sets the same
``PR_SET_PDEATHSIG`` on them (``ray._private.utils.set_kill_on_parent_death_linux``);
not tested here, and a remote cluster's workers end with the job as Ray decides.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid: int) -> None:
    """Initializer of a pool worker whose parent is ``parent_pid``."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            ok = libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):
            ok = False
        if ok:
            if os.getppid() != parent_pid:  # the parent died before prctl took effect
                os._exit(1)
            return
    threading.Thread(target=_watch, args=(parent_pid,), name="parent-watch", daemon=True).start()


def _watch(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(1.0)
    os._exit(1)
