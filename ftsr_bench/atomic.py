"""Files that are either whole or absent: every writer of the suite goes through `replacing`.

A reader (a resumed run, `ftsr-bench compare` re-reading its cells, a person opening a report
while a run writes it) never sees half a file, and a writer that fails leaves the previous file
as it was and no temporary file behind. A failed write raises `WriteError`: one line with the
path and the cause ("No space left on device", with the space left), whatever library wrote
(torch's own file writer reports a full disk as "[enforce fail at inline_container.cc] ...
unexpected pos", and its TorchScript writer aborts the process, so torch files are serialized in
memory and written here). A process killed mid-write leaves its temporary file; the next run in
that folder removes it (`remove_stale_temporaries`).
"""
from __future__ import annotations

import csv
import json
import os
import re
import shutil
from contextlib import contextmanager
from pathlib import Path

# `.{stem}.tmp{pid}{suffix}`: the writer's pid tells whether a temporary is still being written
_TEMPORARY = re.compile(r"^\..+\.tmp(\d+)(\.[^.]*)?$")


class WriteError(OSError):
    """A file that could not be written: the path and the cause in one line."""

    def __str__(self):
        return self.strerror


def write_error(path, e: BaseException) -> WriteError:
    """The WriteError for a failed write of `path` (an OSError, or another library's error)."""
    path = Path(path)
    cause = (e.strerror or str(e)) if isinstance(e, OSError) else (str(e).strip().splitlines() or [type(e).__name__])[0]
    try:
        free = shutil.disk_usage(path.parent if path.parent.exists() else Path.cwd()).free
        space = f"; {free / 2 ** 20:.1f} MB free on its disk" if free < 64 * 2 ** 20 else ""
    except OSError:
        space = ""
    return WriteError(getattr(e, "errno", None) or 0, f"could not write {path}: {cause}{space}")


def temporary_name(path: Path) -> Path:
    """A hidden name beside `path` (the same file system, so the rename is atomic) that keeps
    its suffix: writers such as OpenCV and matplotlib pick the format from it."""
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


@contextmanager
def replacing(path):
    """Yields a temporary path to write; renames it over `path` when the block succeeds and
    removes it when the block raises."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        yield tmp
        tmp.replace(path)
    except WriteError:
        raise
    except OSError as e:
        raise write_error(path, e) from None
    finally:
        if tmp.exists():
            tmp.unlink()


def write_bytes(path, data: bytes) -> Path:
    with replacing(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())   # a full disk can surface only here
    return Path(path)


def remove_stale_temporaries(folder) -> list[Path]:
    """Removes the temporary files in `folder` whose writer is no longer running (a kill
    mid-write), not those of live writers; returns what it removed."""
    removed = []
    folder = Path(folder)
    if not folder.is_dir():
        return removed
    for f in folder.iterdir():
        m = _TEMPORARY.match(f.name)
        if m is None or not f.is_file():
            continue
        pid = int(m.group(1))
        if pid == os.getpid():
            continue   # this process's own write
        try:
            os.kill(pid, 0)
            continue   # alive: its write is in progress
        except ProcessLookupError:
            pass
        except PermissionError:
            continue   # another user's live process
        f.unlink(missing_ok=True)
        removed.append(f)
    return removed



def write_text(path, text: str) -> Path:
    return write_bytes(path, text.encode())


def write_json(path, obj, indent: int = 1) -> Path:
    return write_text(path, json.dumps(obj, indent=indent))


def write_csv(path, rows) -> Path:
    """rows: lists (the header first), written with the csv module's default dialect."""
    with replacing(path) as tmp:
        with open(tmp, "w", newline="") as f:
            csv.writer(f).writerows(rows)
    return Path(path)
