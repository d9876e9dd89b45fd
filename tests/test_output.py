"""All-or-nothing output folders (pinftc/output.py)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from pinftc.errors import OutputError
from pinftc.output import MARKER, default_output_dir, package_versions, staged_output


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
    with staged_output(target) as stage:
        (stage / "old.txt").write_text("old")
    assert sorted(p.name for p in target.iterdir()) == [MARKER, "old.txt"]
    with pytest.raises(OutputError, match="not empty.*--force"), staged_output(target):
        pass
    assert (target / "old.txt").exists()
    with staged_output(target, force=True) as stage:
        (stage / "new.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == [MARKER, "new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_force_never_replaces_a_folder_pinftc_did_not_write(tmp_path: Path) -> None:
    """A mistyped --out (a home or project folder) with --force loses nothing."""
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("years of work")
    with (
        pytest.raises(OutputError, match=r"not written by pinftc.*\.pinftc-output"),
        staged_output(home, force=True),
    ):
        raise AssertionError("the block must not run")
    assert sorted(p.name for p in home.iterdir()) == ["thesis.tex"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["home"]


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


# ------------------------------------------------------------------ issue 8, item 4
def test_a_second_writer_fails_at_once_and_the_first_result_survives(tmp_path: Path) -> None:
    target = tmp_path / "run"
    with staged_output(target) as first:
        (first / "a.txt").write_text("first")
        with (
            pytest.raises(OutputError, match="being written by another pinftc process"),
            staged_output(target),
        ):
            pass
    assert (target / "a.txt").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no lock or staging left


def test_a_target_filled_meanwhile_is_not_replaced_without_force(tmp_path: Path) -> None:
    """A writer that did not take the lock (another tool) fills the target first."""
    target = tmp_path / "run"
    with (
        pytest.raises(OutputError, match="filled by another writer"),
        staged_output(target) as stage,
    ):
        (stage / "mine.txt").write_text("second")
        target.mkdir()
        (target / "theirs.txt").write_text("first")
    assert sorted(p.name for p in target.iterdir()) == ["theirs.txt"]
    assert (target / "theirs.txt").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_two_concurrent_cli_runs_one_wins_and_its_result_is_intact(tmp_path: Path) -> None:
    import subprocess
    import sys

    out = tmp_path / "X"
    argv = [sys.executable, "-m", "pinftc.cli", "run", "--robot", "two_link",
            "--duration", "1.5", "--out", str(out), "--no-html", "-q"]  # fmt: skip
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)]
    procs.append(subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    done = [p.communicate(timeout=120) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], done
    loser = next(err for p, (_, err) in zip(procs, done, strict=True) if p.returncode == 2)
    assert "being written by another pinftc process" in loser or "filled by another" in loser
    import pinftc

    saved = pinftc.Result.load(out / "runs" / "aftsmc")
    assert saved.status == "completed" and saved.t[-1] == pytest.approx(1.5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X"]


def test_a_failed_force_swap_puts_the_old_folder_back(tmp_path: Path, monkeypatch) -> None:
    target = tmp_path / "run"
    target.mkdir()
    (target / "old.txt").write_text("old")
    (target / MARKER).write_text("written by pinftc\n")
    real_rename, real_replace = os.rename, os.replace

    def failing(src, dst, *args, **kwargs):
        if ".partial-" in os.fspath(src):  # moving the new results in fails
            raise OSError(28, "No space left on device")
        return real_rename(src, dst)

    def failing_replace(src, dst, *args, **kwargs):
        if ".partial-" in os.fspath(src):
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(os, "rename", failing)
    monkeypatch.setattr(os, "replace", failing_replace)
    with (
        pytest.raises(OutputError, match="previous contents are unchanged"),
        staged_output(target, force=True) as stage,
    ):
        (stage / "new.txt").write_text("new")
    assert sorted(p.name for p in target.iterdir()) == [MARKER, "old.txt"]
    assert (target / "old.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("force", [False, True])
def test_the_current_folder_and_the_root_are_refused_up_front(
    tmp_path: Path, monkeypatch, force: bool
) -> None:
    cwd = tmp_path / "work"
    cwd.mkdir()
    (cwd / "mine.txt").write_text("keep")
    monkeypatch.chdir(cwd)
    for target in (".", "..", "/"):
        with (
            pytest.raises(OutputError, match="current folder|file system root"),
            staged_output(target, force=force),
        ):
            raise AssertionError("the block must not run")
    assert sorted(p.name for p in cwd.iterdir()) == ["mine.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["work"]
    assert not any(p.name.startswith("..old-") for p in Path("/").iterdir())


# ------------------------------------------------------------------ issue 8, item 8
def test_a_write_error_inside_the_block_is_an_output_error(tmp_path: Path) -> None:
    target = tmp_path / "run"
    with (
        pytest.raises(OutputError, match="No space left on device"),
        staged_output(target) as stage,
    ):
        (stage / "a.txt").write_text("x")
        raise OSError(28, "No space left on device", str(stage / "b.bin"))
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def full_disk_for_html(monkeypatch):
    """Writes of ``*.html`` files fail with ENOSPC, as on a full disk (others succeed)."""
    import errno

    real_fdopen = os.fdopen

    class FullFile:
        def __init__(self, fh) -> None:
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc) -> None:
            self.fh.close()

        def fileno(self) -> int:
            return self.fh.fileno()

        def write(self, data) -> int:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def fdopen(fd, *args, **kwargs):
        fh = real_fdopen(fd, *args, **kwargs)
        return FullFile(fh) if ".html" in os.readlink(f"/proc/self/fd/{fd}") else fh

    monkeypatch.setattr(os, "fdopen", fdopen)


def test_run_whose_playback_page_cannot_be_written_fails(
    tmp_path: Path, capsys, full_disk_for_html
) -> None:
    from pinftc.cli import main

    out = tmp_path / "run"
    rc = main(["run", "--robot", "two_link", "--duration", "0.05", "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pinftc run: error: cannot write"), err
    assert "aftsmc.html" in lines[0] and "No space left on device" in lines[0]
    assert list(tmp_path.iterdir()) == []  # no folder claims to be a complete run
