"""Child processes that do not outlive their parent.

A worker (a PyBullet world, a `compare` cell) that keeps running after its parent died -- a
SIGKILL, an out-of-memory kill -- trains or steps for nobody, holds hundreds of MB and, for
`compare`, races the rerun that trains the same cell. `exit_with_parent` ends the calling
process as soon as its parent is gone: on Linux the kernel sends it SIGKILL when the parent
dies (prctl PR_SET_PDEATHSIG), and everywhere a daemon thread checks the parent's pid once a
second (PR_SET_PDEATHSIG fires when the parent *thread* that started the child exits, which
the check does not depend on).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading

PR_SET_PDEATHSIG = 1   # linux/prctl.h
POLL_S = 1.0


def exit_with_parent(parent_pid: int | None = None) -> None:
    """Make this process end when `parent_pid` (default: the current parent) is gone."""
    parent = os.getppid() if parent_pid is None else int(parent_pid)
    if os.getppid() != parent:   # already gone between the fork and this call
        os._exit(1)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass   # the thread below still ends it
        if os.getppid() != parent:   # died before the prctl took effect
            os._exit(1)

    def watch():
        import time
        while True:
            time.sleep(POLL_S)
            if os.getppid() != parent:
                os._exit(1)
    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
