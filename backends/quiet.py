"""Silencing what C libraries print on the process's stderr, where Python cannot catch it."""
from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def c_stderr_silenced():
    """Point file descriptor 2 at /dev/null for the block, then back.

    For lines that libraries print from C on every use, and that say nothing to a user:
    pybullet's "pybullet build time: ..." on import (once per process: the main one and each
    worker), OpenCV's FFmpeg writer's "tag 'VP90' is not supported with codec id ... 'webm /
    WebM'" on opening a WebM (the muxer has no fourcc table; it encodes VP9 as asked). Keep the
    block to the one call: anything else written to stderr inside it is lost too.
    """
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
