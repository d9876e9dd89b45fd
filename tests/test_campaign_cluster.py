"""Campaigns on a real Dask cluster that loses machines: a real ``dask scheduler`` and
``dask worker`` processes on 127.0.0.1 started here, and ``pinftc campaign --dask`` run as a
user runs it (the CLI in a subprocess), with workers or the scheduler SIGKILLed mid-campaign.

What must hold (issue: "kill -9 of ... a worker at any moment loses at most the runs in
flight and never leaves a corrupt or duplicated row"): a lost worker's runs go to the
others and the campaign ends normally; with no worker left (or no scheduler) the
coordinator stops after ``--worker-timeout`` with exit 1 and a clear message, the stored
rows intact, and a rerun resumes. Every stored row equals a fresh ``pinftc.simulate`` of the
scenario rebuilt from the store.
"""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.campaign import CampaignResult, DaskExecutor, TaskFailure
from pinftc.cli import main

REPO = Path(__file__).resolve().parent.parent
TWO_LINK = REPO / "urdf" / "two_link.urdf"

CAMPAIGN = f"""\
name = "cluster"
duration = 1.5
step = 1e-3
controllers = ["aftsmc", "ctc"]
[base]
robot = {{ urdf = "{TWO_LINK}" }}
initial = {{ q = [0.05, 0.0] }}
reference = {{ kind = "sinusoid", amplitude = [0.1, 0.1], frequency = [2.0, 3.0] }}
[base.controllers.aftsmc]
preset = "paper"
[axes]
"fault.kappa" = [0.1, 0.3, 0.5]
"fault.onset" = [0.1, 0.2, 0.3]
[criteria]
band = 0.05
hold = 0.2
"""
RUNS = 3 * 3 * 2
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """A scheduler and worker processes (each in its own process group) on 127.0.0.1.

    Their ``PYTHONPATH`` has this folder too, so tasks may be functions of this module;
    ``config`` is Dask configuration for all of them (``DASK_...`` variables).
    """

    def __init__(self, folder: Path, config: dict[str, str] | None = None) -> None:
        self.folder = folder
        self.env = {**ENV, "PYTHONPATH": f"{REPO}{os.pathsep}{REPO / 'tests'}", **(config or {})}
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler = self._start(
            ["dask", "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
             "--no-dashboard"]
        )  # fmt: skip
        self.workers: list[subprocess.Popen] = []

    def _start(self, argv: list[str]) -> subprocess.Popen:
        return subprocess.Popen(
            argv,
            env=self.env,
            cwd=self.folder,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )

    def add_workers(self, n: int) -> None:
        """Start ``n`` more ``dask worker`` processes (one thread each) and wait for them."""
        import distributed

        for _ in range(n):
            self.workers.append(
                self._start(
                    ["dask", "worker", self.address, "--nthreads", "1", "--nworkers", "1",
                     "--host", "127.0.0.1", "--no-dashboard", "--death-timeout", "60"]
                )
            )  # fmt: skip
        alive = sum(1 for w in self.workers if w.poll() is None)
        with distributed.Client(self.address, timeout=60) as client:
            client.wait_for_workers(alive, timeout=60)

    def kill(self, proc: subprocess.Popen) -> None:
        """SIGKILL a process and its group (a worker's nanny and its worker process)."""
        if proc.poll() is None:
            os.killpg(os.getpgid(proc.pid), signal.SIGKILL)
        proc.wait(timeout=30)

    def close(self) -> None:
        for proc in [*self.workers, self.scheduler]:
            self.kill(proc)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path)
    try:
        yield c
    finally:
        c.close()


def _campaign(tmp_path: Path) -> tuple[list[str], Path]:
    f = tmp_path / "cluster.toml"
    f.write_text(CAMPAIGN)
    out = tmp_path / "out"
    return [sys.executable, "-m", "pinftc.cli", "campaign", str(f), "--out", str(out),
            "--no-report", "--group-size", "1"], out  # fmt: skip
    # (--group-size 1: one run per task, so a kill lands between and inside runs)


def _rows(db: Path) -> int:
    if not db.is_file():
        return 0
    with sqlite3.connect(db, timeout=10) as con:
        try:
            return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        except sqlite3.OperationalError:  # tables not made yet
            return 0


def _start(argv: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        argv, env=ENV, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


def _wait_for_rows(proc: subprocess.Popen, db: Path, rows: int, also=lambda: True) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if _rows(db) >= rows and also():
            return
        time.sleep(0.02)
    proc.kill()
    raise AssertionError(f"the campaign ended (or hung) before {rows} rows: {proc.communicate()}")


def _check_store(db: Path) -> tuple[int, set[str]]:
    """Integrity, one row per key; the stored (row count, outcomes)."""
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n, distinct = con.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone()
        outcomes = {str(r[0]) for r in con.execute("SELECT DISTINCT outcome FROM runs")}
    assert n == distinct, "duplicated rows"
    return int(n), outcomes


def _metrics_equal_fresh(out: Path, keys: list[str]) -> None:
    """Stored rows equal a fresh simulate of the scenario rebuilt from the store."""
    result = CampaignResult.load(out)
    for key in keys:
        spec = result.run_spec(key)
        fresh = pinftc.simulate(result.scenario(key), spec.controller, gains=dict(spec.gains))
        stored = result.rows[key]["metrics"]
        values = fresh.metrics().values
        assert stored.keys() == values.keys()
        for name, v in values.items():
            assert (np.isnan(v) and np.isnan(stored[name])) or stored[name] == v, (key, name)
        assert result.rows[key]["outcome"] == fresh.outcome().kind


@pytest.mark.filterwarnings("ignore:AFTSMC lam:pinftc.PinftcWarning")  # the paper preset
def test_a_killed_worker_loses_no_run(tmp_path: Path, cluster: Cluster) -> None:
    import distributed

    cluster.add_workers(2)
    argv, out = _campaign(tmp_path)
    db = out / "campaign.sqlite"
    victim = cluster.workers[1]
    with distributed.Client(cluster.address, timeout=60) as watcher:

        def both_busy() -> bool:
            # kill while each worker has runs (in flight, not yet stored): the victim's too
            processing = watcher.processing()
            return len(processing) == 2 and all(processing.values())

        proc = _start([*argv, "--dask", cluster.address, "--worker-timeout", "20"])
        try:
            _wait_for_rows(proc, db, 2, both_busy)
            cluster.kill(victim)
            before = _rows(db)
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert len(watcher.nthreads()) == 1  # the victim is gone for good
    assert proc.returncode == 0, stderr
    assert f"{RUNS} runs recorded" in stdout and "Traceback" not in stderr
    assert before < RUNS, "the kill came after every run was stored"
    n, outcomes = _check_store(db)
    # rescheduled, not recorded as an error: a dead worker is not the run's fault
    assert n == RUNS and "error" not in outcomes
    result = CampaignResult.load(out)
    assert result.complete and len(result.table) == RUNS
    _metrics_equal_fresh(out, list(result.rows)[-4:])  # the last stored: after the kill


@pytest.mark.filterwarnings("ignore:AFTSMC lam:pinftc.PinftcWarning")  # the paper preset
def test_every_worker_lost_stops_in_bounded_time_and_a_rerun_resumes(
    tmp_path: Path, cluster: Cluster
) -> None:
    cluster.add_workers(2)
    argv, out = _campaign(tmp_path)
    argv += ["--dask", cluster.address, "--worker-timeout", "2"]
    db = out / "campaign.sqlite"
    proc = _start(argv)
    try:
        _wait_for_rows(proc, db, 2)
        for worker in cluster.workers:
            cluster.kill(worker)
        killed = time.monotonic()
        _, stderr = proc.communicate(timeout=60)
        waited = time.monotonic() - killed
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, stderr
    assert "no worker has been connected for 2 s" in stderr and "rerun to resume" in stderr
    assert "Traceback" not in stderr
    assert waited < 2 + 15  # the timeout, a poll, the client's shutdown; never forever
    partial, _ = _check_store(db)
    assert 2 <= partial < RUNS
    # no worker at all yet: the same bounded stop, nothing lost or added
    none = subprocess.run(argv, env=ENV, capture_output=True, text=True, timeout=60)
    assert none.returncode == 1 and "no worker has been connected" in none.stderr
    assert _check_store(db)[0] == partial
    # workers back: the rerun runs only what is missing, each run once
    cluster.add_workers(1)
    rerun = subprocess.run(argv, env=ENV, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{partial} already in" in rerun.stderr
    n, _ = _check_store(db)
    assert n == RUNS
    result = CampaignResult.load(out)
    assert result.complete
    keys = list(result.rows)
    _metrics_equal_fresh(out, keys[:2] + keys[-2:])  # stored before the loss, and after


@pytest.mark.filterwarnings("ignore:AFTSMC lam:pinftc.PinftcWarning")  # the paper preset
def test_a_lost_scheduler_stops_with_a_clear_error(tmp_path: Path, cluster: Cluster) -> None:
    cluster.add_workers(1)
    argv, out = _campaign(tmp_path)
    db = out / "campaign.sqlite"
    proc = _start([*argv, "--dask", cluster.address, "--worker-timeout", "30"])
    try:
        _wait_for_rows(proc, db, 2)
        cluster.kill(cluster.scheduler)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, stderr
    assert "connection to the scheduler was lost" in stderr, stderr
    assert "Traceback" not in stderr, stderr
    partial, _ = _check_store(db)
    assert 2 <= partial < RUNS


def _die_at_two(task: int) -> int:
    """Kill this worker process for task 2; the others take a while (so share its worker)."""
    if task == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    time.sleep(0.3)
    return task


def test_a_task_that_kills_its_workers_fails_alone(tmp_path: Path) -> None:
    # Dask gives up on a task after its workers died twice here (allowed-failures = 1),
    # counting every task that was on them. With every task sent to the one worker at once
    # (saturation inf), tasks 3, 4, 5 are on it both times task 2 kills it, so Dask gives
    # up on them too: they are innocent, run again alone, and succeed; task 2 alone fails.
    config = {
        "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "1",
        "DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION": "inf",
    }
    cluster = Cluster(tmp_path, config)
    try:
        cluster.add_workers(1)  # with its nanny, which restarts a killed worker process
        with DaskExecutor(cluster.address, worker_timeout=30) as ex:
            got = dict(ex.map_unordered(_die_at_two, range(6), max_in_flight=6))
            assert sorted(got) == list(range(6))
            assert isinstance(got[2], TaskFailure) and got[2].error == "KilledWorker", got[2]
            assert {t: v for t, v in got.items() if t != 2} == {t: t for t in range(6) if t != 2}
            # the restarted worker process got the one-thread limits too (numba's and BLIS's:
            # a nanny sets only OMP/MKL/OpenBLAS ones itself)
            ex.client.wait_for_workers(1, timeout=60)
            for name in ("NUMBA_NUM_THREADS", "BLIS_NUM_THREADS"):
                assert set(ex.client.run(os.getenv, name).values()) == {"1"}, name
    finally:
        cluster.close()


def test_bad_worker_timeout(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text(CAMPAIGN)
    for bad in ("0", "-1", "nan", "inf"):
        argv = ["campaign", str(f), "--out", str(tmp_path / "o"), "--dask", "local"]
        assert main([*argv, "--worker-timeout", bad]) == 2
    assert not (tmp_path / "o").exists()
    with pytest.raises(pinftc.errors.ParameterError, match="worker_timeout"):
        DaskExecutor("tcp://127.0.0.1:1", worker_timeout=0)


@pytest.mark.parametrize("address", ["bogus://x:1", "tcp://[::1", "inproc://nothing"])
def test_a_malformed_address_is_a_parameter_error_and_leaves_dask_logging_as_it_was(
    address: str,
) -> None:
    import logging

    import distributed  # noqa: F401  # configures its logger on import

    from pinftc.errors import ParameterError

    log = logging.getLogger("distributed")
    before = log.level
    with pytest.raises((ParameterError, pinftc.PinftcError)) as info:
        DaskExecutor(address, timeout=1.0)
    assert address in str(info.value)
    assert log.level == before


def test_dask_logging_is_restored_when_the_last_remote_client_closes() -> None:
    """Executors closed in any order: the level before the first one comes back."""
    import logging

    import distributed  # noqa: F401  # configures its logger on import

    from pinftc.campaign import executors

    log = logging.getLogger("distributed")
    before = log.level
    executors._hold_dask_logs()
    executors._hold_dask_logs()
    assert log.getEffectiveLevel() >= logging.WARNING
    executors._release_dask_logs()  # the first opened closes first
    assert log.getEffectiveLevel() >= logging.WARNING
    executors._release_dask_logs()
    assert log.level == before
