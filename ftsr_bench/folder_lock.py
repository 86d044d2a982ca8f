"""One writer per output folder.

`train` and `compare` hold an exclusive lock on `<out>/.lock` while they write `<out>`: two
runs into one folder would interleave `progress.csv` rows and overwrite each other's
checkpoints, and two compares would train every cell twice. The lock is the kernel's (flock),
so it is released however its holder ends, SIGKILL included, and a stale lock file never blocks
a later run. The file names its holder (pid, command, start time) for the refusal's message.
"""
from __future__ import annotations

import datetime
import fcntl
import os
import sys
from contextlib import contextmanager
from pathlib import Path

LOCK_NAME = ".lock"


class FolderInUse(RuntimeError):
    pass


@contextmanager
def folder_lock(folder, what: str):
    """Holds `folder`'s lock for the block (creating the folder); raises FolderInUse, with the
    holder named, if another process holds it. `what`: this writer, e.g. "ftsr-bench train"."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    f = open(folder / LOCK_NAME, "a+")
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise FolderInUse(f"{folder} is in use by {holder}; valid: wait until it ends, or another --out") from None
        f.seek(0)
        f.truncate()
        started = datetime.datetime.now().isoformat(timespec="seconds")
        f.write(f"pid {os.getpid()} ({what}, started {started})\n")
        f.flush()
        yield
    finally:
        f.close()   # closing the file releases the lock


def holder_command() -> str:
    """This process's command line, shortened, for the lock file."""
    args = [os.path.basename(sys.argv[0])] + sys.argv[1:]
    text = " ".join(args)
    return text if len(text) <= 120 else text[:117] + "..."
