"""The one atomic writer of the package (``ahv_analysis.outputs.atomic_path``).

A reader sees the old file or the whole new one (docs/outputs.md): a writer that fails
half-way leaves the old file and no temporary file; a finished one replaces it.
"""

import json
import os

import pytest

from ahv_analysis.outputs import (atomic_path, atomic_write_bytes, atomic_write_json,
                                  atomic_write_text)


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text("old")
    with pytest.raises(RuntimeError, match="half-way"):
        with atomic_path(path) as tmp:
            tmp.write_text("new, but not finished")
            raise RuntimeError("half-way")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_finished_write_replaces_the_file_and_sets_its_time(tmp_path):
    path = tmp_path / "runs-0000000-0000009.parquet"
    path.write_bytes(b"old")
    atomic_write_bytes(path, b"new", mtime_ns=1_000_000_000)
    assert path.read_bytes() == b"new"
    assert os.stat(path).st_mtime_ns == 1_000_000_000
    atomic_write_json(tmp_path / "study.json", {"runs": 10})
    assert json.loads((tmp_path / "study.json").read_text()) == {"runs": 10}
    atomic_write_text(tmp_path / "a.md", "text")
    assert (tmp_path / "a.md").read_text() == "text"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "a.md", "runs-0000000-0000009.parquet", "study.json"]


def test_the_temporary_name_is_hidden_and_ends_in_tmp(tmp_path):
    # a study's resume removes stale "*.tmp" files (simulation/montecarlo.py), and a
    # glob of "runs-*.parquet" must not see a chunk being written
    with atomic_path(tmp_path / "runs-0000000-0000009.parquet") as tmp:
        assert tmp.name.startswith(".") and tmp.name.endswith(".tmp")
        assert tmp.parent == tmp_path
        tmp.write_bytes(b"x")
        assert not list(tmp_path.glob("runs-*.parquet"))
        assert list(tmp_path.glob("*.tmp")) == [tmp]
