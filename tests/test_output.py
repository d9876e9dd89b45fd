"""All-or-nothing output folders (pinftc/output.py)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from pinftc.errors import OutputError
from pinftc.output import default_output_dir, package_versions, staged_output


def test_success_renames_the_staging_folder_with_a_normal_mode(tmp_path: Path) -> None:
    target = tmp_path / "run"
    with staged_output(target) as stage:
        (stage / "a.txt").write_text("x")
        assert not target.exists()  # nothing visible until the block ends
    assert (target / "a.txt").read_text() == "x"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o777 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_failure_leaves_nothing(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError), staged_output(tmp_path / "run") as stage:
        (stage / "half.txt").write_text("x")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_non_empty_folder_is_refused_unless_forced(tmp_path: Path) -> None:
    target = tmp_path / "run"
    target.mkdir()
    (target / "old.txt").write_text("old")
    with pytest.raises(OutputError, match="not empty.*--force"), staged_output(target):
        pass
    assert (target / "old.txt").exists()
    with staged_output(target, force=True) as stage:
        (stage / "new.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_parent_that_is_a_file_is_named(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputError, match="is a file"), staged_output(tmp_path / "file" / "x"):
        pass


def test_unwritable_parent_is_refused(tmp_path: Path, monkeypatch) -> None:
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o500)
    # CI runs as root, which may write anywhere: make the access check see what a user would.
    monkeypatch.setattr(os, "access", lambda path, mode: Path(path) != ro)
    with pytest.raises(OutputError, match="not writable"), staged_output(ro / "deeper" / "x"):
        pass
    assert list(ro.iterdir()) == []


def test_default_output_dir_is_new_and_versions_are_listed(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    first = default_output_dir("pinftc-run")
    first.mkdir()
    second = default_output_dir("pinftc-run")
    assert second != first and not second.exists() and second.parent == tmp_path
    versions = package_versions()
    assert {"python", "pinftc", "pin", "numpy"} <= set(versions)
