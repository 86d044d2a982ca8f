"""Every file the suite writes is whole or absent (ftsr_bench/atomic.py)."""
import json

import pytest

from ftsr_bench import atomic


def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "results.json"
    atomic.write_json(path, {"success_rate": 96.5})
    with pytest.raises(RuntimeError, match="writer failed"):
        with atomic.replacing(path) as tmp:
            tmp.write_text('{"success_rate": 1')    # half a file ...
            raise RuntimeError("writer failed")     # ... and the writer dies
    assert json.loads(path.read_text()) == {"success_rate": 96.5}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]


def test_the_temporary_keeps_the_suffix_and_the_directory(tmp_path):
    # OpenCV and matplotlib choose the container / image format from the suffix, and the rename
    # is atomic only within one file system
    out = tmp_path / "new" / "video.webm"
    with atomic.replacing(out) as tmp:
        assert tmp.suffix == ".webm" and tmp.parent == out.parent and tmp.name.startswith(".")
        assert not out.exists()
        tmp.write_bytes(b"x")
    assert out.read_bytes() == b"x" and sorted(p.name for p in out.parent.iterdir()) == ["video.webm"]


def test_csv_rows_round_trip(tmp_path):
    path = atomic.write_csv(tmp_path / "eval.csv", [["iteration", "success_rate"], [50, 2.0], [100, 8.0]])
    assert path.read_text().splitlines() == ["iteration,success_rate", "50,2.0", "100,8.0"]
