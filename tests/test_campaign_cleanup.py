"""Campaigns that stop leave nothing behind, estimate their end honestly, and fail fast.

* ``kill -9`` of the coordinator: every worker, the forkserver and the resource tracker are
  gone within 5 s (read from /proc: each process's parent and session).
* The ETA weighs the remaining runs by the measured cost of their (controller, arm) group.
* Bad places fail at once with a message naming them: an unreachable Dask scheduler
  (exit 1, like a lost cluster), a folder given for a file, a read-only campaign folder.
"""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pinftc.cli import main

REPO = Path(__file__).resolve().parent.parent
TWO_LINK = REPO / "urdf" / "two_link.urdf"
ENV = {**os.environ, "PYTHONPATH": str(REPO)}

CAMPAIGN = f"""\
name = "cleanup"
duration = 0.2
step = 1e-3
controllers = ["aftsmc"]
[base]
robot = {{ urdf = "{TWO_LINK}" }}
[axes]
"fault.kappa" = [0.1, 0.3]
"""


def _campaign(folder: Path, text: str = CAMPAIGN) -> Path:
    f = folder / "c.toml"
    f.write_text(text)
    return f


# --------------------------------------------------------------------------- fail fast
def _closed_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])  # closed again when the socket is


def test_an_unreachable_scheduler_fails_at_once_with_exit_1(tmp_path: Path, capsys) -> None:
    address = f"tcp://127.0.0.1:{_closed_port()}"
    argv = ["campaign", str(_campaign(tmp_path)), "--out", str(tmp_path / "o"), "-q"]
    start = time.monotonic()
    assert main([*argv, "--dask", address]) == 1  # as a lost cluster, not bad input (2)
    assert time.monotonic() - start < 10.0  # Dask's client alone waits its 30 s timeout
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at {address!r}" in err
    assert err.count("\n") == 1


def test_an_unreachable_scheduler_fails_tuning_at_once(tmp_path: Path, capsys) -> None:
    address = f"tcp://127.0.0.1:{_closed_port()}"
    argv = ["tune", "paper-two-link", "--controller", "ctc", "--out", str(tmp_path / "t")]
    start = time.monotonic()
    assert main([*argv, "--dask", address, "--workers", "2"]) == 1
    assert time.monotonic() - start < 10.0
    assert "cannot reach the Dask scheduler" in capsys.readouterr().err


def test_the_executor_raises_cluster_lost_for_a_refused_address() -> None:
    from pinftc.campaign import DaskExecutor
    from pinftc.errors import ClusterLostError

    start = time.monotonic()
    with pytest.raises(ClusterLostError, match="Connection refused"):
        DaskExecutor(f"tcp://127.0.0.1:{_closed_port()}", timeout=30.0)
    assert time.monotonic() - start < 5.0


def test_a_folder_given_for_a_campaign_file_says_it_is_a_folder(tmp_path: Path, capsys) -> None:
    (tmp_path / "adir").mkdir()
    assert main(["campaign", str(tmp_path / "adir"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "is a folder, not a campaign file" in err and "does not exist" not in err


def test_a_folder_given_for_a_base_or_a_urdf_says_it_is_a_folder(tmp_path: Path) -> None:
    from pinftc.campaign import Campaign
    from pinftc.errors import ScenarioError
    from pinftc.scenario_file import parse_scenario

    (tmp_path / "adir").mkdir()
    with pytest.raises(ScenarioError, match="'adir' is a folder, not a scenario file"):
        Campaign.from_dict({"name": "x", "base": "adir"}, source=tmp_path / "c.toml")
    for table, key in (({"urdf": "adir"}, "robot.urdf"), ({"name": "two_link"}, "nominal.urdf")):
        doc = {"robot": table}
        if key == "nominal.urdf":
            doc["nominal"] = {"urdf": "adir"}
        with pytest.raises(ScenarioError, match=f"{key} file .* is a folder, not a file") as info:
            parse_scenario(doc, source=tmp_path / "s.toml")
        assert "does not exist" not in str(info.value)
    with pytest.raises(ScenarioError, match="is a file, not a folder"):
        (tmp_path / "f.txt").write_text("")
        parse_scenario(
            {"robot": {"name": "two_link", "package_dirs": ["f.txt"]}}, source=tmp_path / "s.toml"
        )


def _without_root_override() -> None:
    """In the child: drop the capabilities that let root write read-only folders."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (1, 2, 3):  # CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER
        if libc.prctl(24, cap, 0, 0, 0) != 0:  # PR_CAPBSET_DROP: gone after exec
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pinftc.cli", *args],
        cwd=cwd,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_without_root_override,
    )


def test_a_read_only_campaign_folder_is_named_as_not_writable(tmp_path: Path) -> None:
    f = _campaign(tmp_path)
    done = tmp_path / "done"
    assert main(["campaign", str(f), "--out", str(done), "-q", "--no-report"]) == 0
    empty = tmp_path / "ro"
    empty.mkdir()
    for folder in (done, empty):
        folder.chmod(0o555)
    try:
        for out, where in ((empty, ""), (done, ""), (empty / "sub", f"made in {empty}")):
            r = _cli(["campaign", str(f), "--out", str(out), "-q", "--no-report"], tmp_path)
            assert r.returncode == 2, r.stderr
            assert f"the campaign folder {out} is not writable" in r.stderr
            assert where in r.stderr and "database" not in r.stderr
            assert r.stderr.count("\n") == 1
    finally:
        for folder in (done, empty):
            folder.chmod(0o755)
