"""Files that are either whole or absent: every writer of the suite goes through `replacing`.

A reader (a resumed run, `ftsr-bench compare` re-reading its cells, a person opening a report
while a run writes it) never sees half a file, and a writer that fails leaves the previous file
as it was and no temporary file behind.
"""
from __future__ import annotations

import csv
import json
import os
from contextlib import contextmanager
from pathlib import Path


def temporary_name(path: Path) -> Path:
    """A hidden name beside `path` (the same file system, so the rename is atomic) that keeps
    its suffix: writers such as OpenCV and matplotlib pick the format from it."""
    return path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")


@contextmanager
def replacing(path):
    """Yields a temporary path to write; renames it over `path` when the block succeeds and
    removes it when the block raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        yield tmp
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path, text: str) -> Path:
    with replacing(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path, obj, indent: int = 1) -> Path:
    return write_text(path, json.dumps(obj, indent=indent))


def write_csv(path, rows) -> Path:
    """rows: lists (the header first), written with the csv module's default dialect."""
    with replacing(path) as tmp:
        with open(tmp, "w", newline="") as f:
            csv.writer(f).writerows(rows)
    return Path(path)
