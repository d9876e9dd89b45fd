"""Campaigns that stop leave nothing behind, estimate their end honestly, and fail fast.

* ``kill -9`` of the coordinator: every worker, the forkserver and the resource tracker are
  gone within 5 s (read from /proc: each process's parent and session).
* The ETA weighs the remaining runs by the measured cost of their (controller, arm) group.
* Bad places fail at once with a message naming them: an unreachable Dask scheduler
  (exit 1, like a lost cluster), a folder given for a file, a read-only campaign folder.
"""

from __future__ import annotations

import ctypes
import io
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


# --------------------------------------------------------------------------- kill -9
def _session(sid: int) -> dict[int, tuple[int, str]]:
    """Live processes of session ``sid`` (zombies left out): pid -> (parent pid, command)."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            fields = stat[stat.rindex(")") + 2 :].split()
            command = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError):
            continue  # ended meanwhile
        if int(fields[3]) == sid and fields[0] not in ("Z", "X"):
            out[int(entry)] = (int(fields[1]), command)
    return out


LONG = (
    CAMPAIGN.replace("duration = 0.2", "duration = 4.0").replace(
        '"fault.kappa" = [0.1, 0.3]', '"fault.kappa" = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]'
    )
    + "[execution]\ngroup_size = 1\n"
)


def test_kill_9_of_the_coordinator_leaves_no_process_behind(tmp_path: Path) -> None:
    """Workers busy in compiled runs (which hold the GIL), forkserver, resource tracker."""
    argv = [sys.executable, "-m", "pinftc.cli", "campaign", str(_campaign(tmp_path, LONG))]
    argv += ["--out", str(tmp_path / "out"), "--workers", "2", "-q", "--no-report"]
    proc = subprocess.Popen(
        argv, env=ENV, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # the forkserver's children are the workers
            procs = _session(proc.pid)
            forkservers = [p for p, (_, cmd) in procs.items() if "forkserver" in cmd]
            workers = [p for p, (ppid, _) in procs.items() if ppid in forkservers]
            if len(workers) == 2 and any("resource_tracker" in c for _, c in procs.values()):
                break
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.1)
        else:
            raise AssertionError(f"no two workers in 120 s: {_session(proc.pid)}")
        time.sleep(1.0)  # the workers are in their first runs
        assert len(_session(proc.pid)) == 5  # coordinator, tracker, forkserver, 2 workers
        proc.kill()
        proc.wait()
        end = time.monotonic() + 5.0
        while _session(proc.pid) and time.monotonic() < end:
            time.sleep(0.1)
        assert _session(proc.pid) == {}
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in _session(proc.pid):  # what this test started, if anything was left
            os.kill(pid, 9)
        if proc.stderr is not None:
            proc.stderr.close()


def test_die_with_keeps_workers_only_while_the_coordinator_lives() -> None:
    """The worker side alone, with a stand-in coordinator (a child of this test)."""
    code = (
        "import sys, time\n"
        "from pinftc.campaign.executors import die_with\n"
        "die_with(int(sys.argv[1]), parent_death=False)\n"
        "print('watching', flush=True)\n"
        "time.sleep(60)\n"
    )
    coordinator = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    worker = subprocess.Popen(
        [sys.executable, "-c", code, str(coordinator.pid)],
        env=ENV,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert worker.stdout is not None and worker.stdout.readline() == "watching\n"
        time.sleep(0.5)
        assert worker.poll() is None  # the coordinator lives: so does the worker
        coordinator.kill()  # a zombie until reaped: ended all the same
        assert worker.wait(timeout=5) == 1
    finally:
        for p in (coordinator, worker):
            if p.poll() is None:
                p.kill()
            p.wait()
        if worker.stdout is not None:
            worker.stdout.close()


# --------------------------------------------------------------------------- ETA
class _Spec:
    """What the ETA reads of a run spec."""

    def __init__(self, controller: str, arm: str, mode: str = "continuous") -> None:
        self.key = f"{controller}-{arm}"
        self.controller = controller
        self.scenario = {"robot": {"name": arm}, "mode": {"kind": mode}}


class _Record:
    def __init__(self, wall_s: float) -> None:
        self.outcome = "recovered"
        self.wall_s = wall_s
        self.message = ""


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_eta_weighs_remaining_runs_by_their_groups_measured_cost() -> None:
    """Two workers; ctc runs cost 1 s, ref25 runs 10 s, panda runs 4 s (a fake clock)."""
    from pinftc.commands.campaign import _ProgressPrinter

    cost = {("ctc", "two_link"): 1.0, ("ref25", "two_link"): 10.0, ("ctc", "panda"): 4.0}
    runs = [_Spec("ctc", "two_link") for _ in range(20)]
    runs += [_Spec("ref25", "two_link") for _ in range(6)]
    runs += [_Spec("ctc", "panda") for _ in range(4)]
    clock, stream = _Clock(), io.StringIO()
    printer = _ProgressPrinter(len(runs), 0, stream, False, remaining=runs, clock=clock)
    # Finished in the first 15 s on 2 workers: 10 ctc runs (5 s each worker), then one
    # ref25 and one panda run side by side (the panda worker idles 6 s of those 10).
    finished = [runs[i] for i in range(10)] + [runs[20], runs[26]]
    for i, spec in enumerate(finished):
        clock.now = 100.0 + (15.0 if i == len(finished) - 1 else 9.0)  # one line each 5 s
        wall = cost[spec.controller, spec.scenario["robot"]["name"]]
        printer(i + 1, len(runs), spec, _Record(wall))
    busy = 10 * 1.0 + 10.0 + 4.0  # [s] of run time in 15 s of wall time
    left = 10 * 1.0 + 5 * 10.0 + 3 * 4.0  # the remaining runs at their groups' costs [s]
    expected = left / (busy / 15.0)
    line = stream.getvalue().splitlines()[-1]
    assert line == f"pinftc campaign: 12/30 runs done, 0 failed, ETA {expected:.0f} s"
    # the run-count rate would say 18 runs / (12 runs / 15 s) = 22 s; the costs say 45 s
    assert round(expected) == 45 and round(18 / (12 / 15.0)) == 22


def test_a_group_with_no_finished_run_takes_the_overall_mean() -> None:
    from pinftc.commands.campaign import CostEta

    a, b = _Spec("aftsmc", "two_link"), _Spec("aftsmc", "two_link", "sampled")
    eta = CostEta([a, a, b, b])
    assert eta.eta(1.0) != eta.eta(1.0)  # NaN: nothing measured yet
    eta.finished(a, 2.0)
    assert eta.eta(2.0) == (1 + 2) * 2.0  # one a left and two b at a's 2 s, one worker
    eta.finished(b, 6.0)
    assert eta.eta(8.0) == 1 * 2.0 + 1 * 6.0
    eta.finished(a, 2.0)
    eta.finished(b, 6.0)
    assert eta.eta(16.0) == 0.0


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
