"""Campaigns: files, resolved runs and keys, executors (serial, processes, a real
LocalCluster, a real dask scheduler + worker), the SQLite store with resume after SIGKILL,
the table, replay and the report."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import pinftc
from pinftc.campaign import Campaign, CampaignResult, ProcessExecutor, SerialExecutor
from pinftc.campaign.executors import DaskExecutor, TaskFailure
from pinftc.campaign.runs import canonical_json, run_key
from pinftc.campaign.spec import resolve_campaign_path
from pinftc.cli import main

REPO = Path(__file__).resolve().parent.parent
TWO_LINK = REPO / "urdf" / "two_link.urdf"

ISSUE_EXAMPLE = """\
name = "two-link-joint-sweep"
base = "paper-two-link"        # shipped scenario name or path; or  [base] robot = "panda"
duration = 6.0                 # overrides of the base
controllers = ["aftsmc", "ctc"]
[axes]                         # full product unless [sampling] says otherwise
"fault.joints" = [["joint1"], ["joint2"], "all"]
"fault.kappa"  = [0.1, 0.3, 0.5, 0.7, 0.9]
"fault.onset"  = [2.0, 4.0]
[criteria]
band = 0.01
"""

TINY = """\
name = "tiny"
duration = 0.6
step = 1e-3
controllers = ["aftsmc", "ctc"]
[base]
robot = {{ urdf = "{urdf}" }}
initial = {{ q = [0.05, 0.0] }}
reference = {{ kind = "sinusoid", amplitude = [0.1, 0.1], frequency = [2.0, 3.0] }}
[base.controllers.aftsmc]
preset = "paper"
[axes]
"fault.kappa" = [0.1, 0.5]
"fault.onset" = [0.1, 0.3]
[criteria]
band = 0.05
hold = 0.2
"""

FIELDS = ("t", "q", "v", "tau", "e1", "e2", "controller_state")


def _tiny(tmp_path: Path, urdf: Path = TWO_LINK, extra: str = "") -> Path:
    f = tmp_path / "tiny.toml"
    f.write_text(TINY.format(urdf=urdf).replace("[axes]\n", "[axes]\n" + extra))
    return f


def _metrics_equal(stored: dict, fresh: dict) -> None:
    assert stored.keys() == fresh.keys()
    for k, v in fresh.items():
        assert (np.isnan(v) and np.isnan(stored[k])) or stored[k] == v, k


# --------------------------------------------------------------------------- files
def test_issue_example_resolves_as_the_equivalent_scenario_files(tmp_path: Path) -> None:
    f = tmp_path / "sweep.toml"
    f.write_text(ISSUE_EXAMPLE)
    campaign = Campaign.from_file(f)
    runs = campaign.runs()
    assert len(runs) == 3 * 5 * 2 * 2 and len({r.key for r in runs}) == len(runs)
    assert [r.key for r in Campaign.from_file(f).runs()] == [r.key for r in runs]  # stable
    paper = (REPO / "scenarios" / "paper-two-link.toml").read_text()
    for run in runs[::7]:
        lv = run.levels
        joints = json.dumps(lv["fault.joints"])
        # the same run written by hand as a scenario file: an independent resolution
        text = paper.replace("duration = 10.0", "duration = 6.0").replace(
            'joints = "all"\nonset = 5.0', f"joints = {joints}\nonset = {lv['fault.onset']}"
        )
        text = text.replace("kappa = 0.3", f"kappa = {lv['fault.kappa']}")
        text = text.replace("[metrics]", "[criteria]\nband = 0.01\n\n[metrics]")
        by_hand = tmp_path / "by-hand.toml"
        by_hand.write_text(text)
        sf = pinftc.load_scenario_file(by_hand)
        assert run.scenario == sf.scenario.to_dict()
        assert run.gains == sf.controller(run.controller).gains.to_dict()
    aftsmc = next(r for r in runs if r.controller == "aftsmc")
    assert aftsmc.gains == pinftc.AFTSMCGains.paper().to_dict()  # the base file's preset


def test_key_is_the_hash_of_canonical_json() -> None:
    scenario = {"b": 0.1 + 0.2, "a": [1.0, None], "c": "x"}
    text = '{"controller":"ctc","gains":{"kp":400.0},"scenario":{"a":[1.0,null],"b":0.30000000000000004,"c":"x"}}'  # noqa: E501
    assert canonical_json({"scenario": scenario, "controller": "ctc", "gains": {"kp": 400.0}}) == (
        text
    )
    assert run_key(scenario, "ctc", {"kp": 400.0}) == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert run_key({**scenario, "b": 0.3}, "ctc", {"kp": 400.0}) != run_key(
        scenario, "ctc", {"kp": 400.0}
    )


def test_bad_campaign_file_reports_every_problem_at_once(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(
        textwrap.dedent(
            """\
            name = "bad"
            base = "paper-two-link"
            controllers = ["aftsmc", "nosuch"]
            colour = "red"
            [axes]
            "fault.kappa" = [0.5, 1.5]
            "fault.joints" = [["joint1"], ["elbow"]]
            "nominal.scale" = []
            "wheels.count" = [1, 2]
            [sampling]
            method = "latin"
            [criteria]
            band = -1
            """
        )
    )
    with pytest.raises(pinftc.errors.ScenarioError) as exc:
        Campaign.from_file(f)
    text = "\n".join(exc.value.problems)
    for expected in (
        "colour is not a known key",
        "controllers[1] 'nosuch' is not a controller",
        "axes.nominal.scale must be a non-empty list",
        "sampling.method must be one of grid, random, sobol",
        "criteria.band must be a finite number > 0",
        "axes.fault.kappa = 1.5: faults[0].kappa must be <= 1",
        'axes.fault.joints = ["elbow"]: faults[0].joints[0]',
        "axes.wheels.count = 1: is not a scenario field",
    ):
        assert expected in text, text
    assert main(["campaign", str(f), "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_python_in_the_base_is_refused(tmp_path: Path) -> None:
    (tmp_path / "evil.py").write_text("import os\nos.environ['PINFTC_PWNED'] = '1'\n")
    base = tmp_path / "base.toml"
    base.write_text(
        '[robot]\nname = "two_link"\n[reference]\nkind = "python"\nfunction = "evil.py:ref"\n'
    )
    f = tmp_path / "c.toml"
    f.write_text(f'name = "c"\nbase = "{base}"\n')
    with pytest.raises(pinftc.errors.ScenarioError, match="uses Python"):
        Campaign.from_file(f)
    assert "PINFTC_PWNED" not in os.environ


def test_shipped_names_are_never_shadowed(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper-faults").write_text('name = "planted"\nbase = "paper-two-link"\n')
    assert resolve_campaign_path("paper-faults") == REPO / "campaigns" / "paper-faults.toml"
    c = Campaign.from_file("paper-faults")
    assert c.name == "paper-faults" and len(c.runs()) == 3 * 5 * 2 * 3
    assert {r.controller for r in c.runs()} == {"aftsmc", "ref25", "ref27"}
    panda = Campaign.from_file("panda-single-joint")
    assert len(panda.runs()) == 7 * 5 * 2
    assert all(len(r.scenario["faults"][0]["joints"]) == 1 for r in panda.runs())


def test_axes_for_other_fields_and_sampling(tmp_path: Path) -> None:
    f = _tiny(tmp_path)
    text = f.read_text().split("[axes]")[0]
    f.write_text(
        text
        + textwrap.dedent(
            """\
            [axes]
            "q0_offset" = [0.0, [0.01, -0.02]]
            "disturbance.amplitude" = [[1.0, 2.0]]
            "mode.position_noise" = [1e-5]
            "seed" = [3, 4]
            "nominal.scale" = { low = 0.8, high = 1.2 }
            "fault.kind" = ["bias"]
            "fault.bias" = [[0.5, 0.0]]
            [sampling]
            method = "sobol"
            n = 8
            seed = 11
            """
        )
    )
    runs = Campaign.from_file(f).runs()
    again = Campaign.from_file(f).runs()
    assert [r.key for r in runs] == [r.key for r in again]  # seeded
    scales = {r.levels["nominal.scale"] for r in runs}
    assert len(scales) == 8 and all(0.8 <= s < 1.2 for s in scales)
    for r in runs:
        d = r.scenario
        assert d["nominal"]["inertia_scale"] == r.levels["nominal.scale"]
        assert d["disturbance"]["amplitude"] == [1.0, 2.0]
        assert d["mode"]["kind"] == "sampled" and d["mode"]["position_noise"] == 1e-5
        assert d["mode"]["seed"] == r.levels["seed"]
        assert d["faults"][0]["kind"] == "bias" and d["faults"][0]["bias"] == [0.5, 0.0]
        offset = np.broadcast_to(r.levels["q0_offset"], (2,))
        assert d["q0"] == (np.array([0.05, 0.0]) + offset).tolist()
    f.write_text(f.read_text().replace('method = "sobol"', 'method = "grid"'))
    with pytest.raises(pinftc.errors.ScenarioError) as exc:
        Campaign.from_file(f)
    assert "ranges need [sampling] random or sobol" in str(exc.value)
    assert "sampling.n is only used with method random or sobol" in str(exc.value)


# --------------------------------------------------------------------------- running
@pytest.mark.filterwarnings("ignore:AFTSMC lam:pinftc.PinftcWarning")  # the paper preset
def test_serial_run_records_errors_resumes_and_keeps_valid_rows(tmp_path: Path) -> None:
    good, doomed = tmp_path / "good.urdf", tmp_path / "doomed.urdf"
    shutil.copy(TWO_LINK, good)
    shutil.copy(TWO_LINK, doomed)
    f = _tiny(tmp_path, good, extra='"robot" = ["PLACEHOLDER_G", "PLACEHOLDER_D"]\n')
    text = f.read_text().replace("PLACEHOLDER_G", str(good)).replace("PLACEHOLDER_D", str(doomed))
    f.write_text(text)
    campaign = Campaign.from_file(f)
    runs = campaign.runs()
    assert len(runs) == 2 * 2 * 2 * 2
    doomed.write_text("<robot name='broken'><link name=")  # runs on it will raise
    calls: list[str] = []
    out = tmp_path / "out"
    result = campaign.run(
        out, executor=SerialExecutor(), progress=lambda d, n, s, r: calls.append(s.key)
    )
    assert len(calls) == len(runs) and result.complete
    table = result.table
    metric_names = list(runs[0].simulate().metrics().values)  # a run on the good arm
    assert list(table.columns) == [
        "key",
        "controller",
        "robot",
        "fault.kappa",
        "fault.onset",
        *metric_names,
        "outcome",
        "wall_s",
        "feasible",
        "feasibility_joint",
        "feasibility_margin",
        "feasibility_margin_pct",
    ]
    errors = table[table.outcome == "error"]
    assert len(errors) == 8 and set(errors.robot) == {str(doomed)}
    assert errors.feasible.isna().all() and errors.feasibility_margin.isna().all()
    assert all("cannot parse URDF" in result.rows[k]["message"] for k in errors.key)
    assert errors[metric_names].isna().all().all()
    ok = table[table.outcome != "error"]
    assert len(ok) == 8 and set(ok.outcome) <= {"recovered", "degraded"}
    for key in ok.key:  # every row equals a fresh simulate of the rebuilt scenario
        spec = result.run_spec(key)
        fresh = pinftc.simulate(result.scenario(key), spec.controller, gains=dict(spec.gains))
        _metrics_equal(result.rows[key]["metrics"], fresh.metrics().values)
        assert result.rows[key]["outcome"] == fresh.outcome().kind
    for name in ("runs.parquet", "runs.csv"):
        back = pd.read_parquet(out / name) if name.endswith("parquet") else pd.read_csv(out / name)
        assert list(back.columns) == list(table.columns) and len(back) == len(table)
    # rerun: nothing to do (error rows are records too: not retried once the file is fixed)
    shutil.copy(TWO_LINK, doomed)
    calls.clear()
    Campaign.from_file(f).run(out, executor=SerialExecutor(), progress=lambda *a: calls.append(1))
    assert calls == []
    # a changed file: new runs only, still-valid rows kept
    f.write_text(text.replace('"fault.kappa" = [0.1, 0.5]', '"fault.kappa" = [0.1, 0.5, 0.9]'))
    calls.clear()
    bigger = Campaign.from_file(f).run(
        out, executor=SerialExecutor(), progress=lambda d, n, s, r: calls.append(s.levels)
    )
    assert len(calls) == 8 and all(c["fault.kappa"] == 0.9 for c in calls)
    assert len(bigger.table) == 24
    loaded = CampaignResult.load(out)
    assert loaded.table.equals(bigger.table)


def _boom(task: int) -> int:
    if task == 3:
        raise ValueError("three is bad")
    return task * task


def _die(task: int) -> int:
    if task == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return task


def test_serial_executor_contract() -> None:
    got = dict(SerialExecutor().map_unordered(_boom, range(6)))
    assert {k: v for k, v in got.items() if k != 3} == {i: i * i for i in range(6) if i != 3}
    assert got[3] == TaskFailure("ValueError", "three is bad")


def test_process_executor(tmp_path: Path) -> None:
    campaign = Campaign.from_file(_tiny(tmp_path))
    serial = campaign.run(tmp_path / "serial", executor=SerialExecutor())
    with ProcessExecutor(2) as ex:
        # bit for bit the serial results, in groups of 2 runs per task
        parallel = campaign.run(tmp_path / "procs", executor=ex, max_in_flight=3, group_size=2)
        for key, row in serial.rows.items():
            _metrics_equal(parallel.rows[key]["metrics"], row["metrics"])
            assert parallel.rows[key]["outcome"] == row["outcome"]
        # a task that raises is a TaskFailure; the others still come back
        got = dict(ex.map_unordered(_boom, range(6), max_in_flight=2))
        assert {k: v for k, v in got.items() if k != 3} == {i: i * i for i in range(6) if i != 3}
        assert got[3] == TaskFailure("ValueError", "three is bad")
        # a worker killed mid-task: the pool is rebuilt, every task still yields once
        died = list(ex.map_unordered(_die, range(5)))
    assert sorted(t for t, _ in died) == list(range(5))
    lost = dict(died)[2]
    assert isinstance(lost, TaskFailure) and "died" in lost.message
    assert all(v == t for t, v in died if t != 2)


@pytest.fixture
def local_cluster():
    ex = DaskExecutor("local", workers=1, timeout=60)
    try:
        yield ex
    finally:
        ex.close()


def test_dask_local_cluster(tmp_path: Path, local_cluster) -> None:
    campaign = Campaign.from_file(_tiny(tmp_path))
    result = campaign.run(tmp_path / "dask", executor=local_cluster)
    serial = campaign.run(tmp_path / "serial", executor=SerialExecutor())
    assert result.complete and result.rows.keys() == serial.rows.keys()
    for key, row in serial.rows.items():
        _metrics_equal(result.rows[key]["metrics"], row["metrics"])
    got = dict(local_cluster.map_unordered(_boom, range(5), max_in_flight=2))
    assert got[4] == 16 and isinstance(got[3], TaskFailure) and "three" in got[3].message


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def dask_pair(tmp_path: Path):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    common = {
        "env": env,
        "cwd": tmp_path,
        "stdout": subprocess.DEVNULL,
        "stderr": subprocess.DEVNULL,
    }
    procs = [
        subprocess.Popen(
            ["dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            start_new_session=True,
            **common,
        )
    ]
    try:
        procs.append(
            subprocess.Popen(
                ["dask", "worker", address, "--nthreads", "1", "--nworkers", "1",
                 "--host", "127.0.0.1", "--no-dashboard", "--death-timeout", "60"],
                start_new_session=True,
                **common,
            )
        )  # fmt: skip
        import distributed

        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            with_group = os.getpgid(p.pid) if p.poll() is None else None
            if with_group is not None:
                os.killpg(with_group, signal.SIGKILL)
            p.wait(timeout=30)


@pytest.mark.filterwarnings("ignore:AFTSMC lam:pinftc.PinftcWarning")  # the paper preset
def test_dask_scheduler_and_worker_processes(tmp_path: Path, dask_pair, capsys) -> None:
    f = _tiny(tmp_path)
    out = tmp_path / "out"
    assert main(["campaign", str(f), "--out", str(out), "--dask", dask_pair, "--no-report"]) == 0
    assert "8 runs recorded" in capsys.readouterr().out
    result = CampaignResult.load(out)
    for key in list(result.rows)[:2]:
        fresh = result.simulate(key)
        _metrics_equal(result.rows[key]["metrics"], fresh.metrics().values)


def _rows(db: Path) -> int:
    if not db.is_file():
        return 0
    with sqlite3.connect(db, timeout=10) as con:
        try:
            return int(con.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        except sqlite3.OperationalError:  # tables not made yet
            return 0


def _start_and_wait(argv: list[str], env: dict, db: Path, rows: int) -> subprocess.Popen:
    proc = subprocess.Popen(
        argv, env=env, start_new_session=True, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and _rows(db) < rows:
        time.sleep(0.05)
    assert proc.poll() is None, "the campaign finished before it could be stopped"
    return proc


def _group_gone(pgid: int) -> bool:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


@pytest.mark.filterwarnings("ignore:AFTSMC lam:pinftc.PinftcWarning")  # the paper preset
def test_sigterm_then_sigkill_of_the_coordinator_then_resume(tmp_path: Path) -> None:
    f = _tiny(tmp_path).read_text()
    f = f.replace("duration = 0.6", "duration = 1.5").replace(
        '"fault.onset" = [0.1, 0.3]', '"fault.onset" = [0.1, 0.2, 0.3]'
    )
    (tmp_path / "tiny.toml").write_text(f)
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "pinftc.cli", "campaign", str(tmp_path / "tiny.toml"),
            "--out", str(out), "--workers", "1", "--no-report", "-q",
            "--group-size", "1"]  # fmt: skip
    # (--group-size 1: one run per task, so the campaign is stoppable between runs)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    db = out / "campaign.sqlite"
    # SIGTERM: stop submitting, keep what finished, exit 143, leave no worker behind
    proc = _start_and_wait(argv, env, db, 1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "terminated" in err and "Traceback" not in err
    assert _group_gone(proc.pid), "worker processes outlived the coordinator"
    after_term = _rows(db)
    assert 1 <= after_term < 12
    # SIGKILL of the coordinator and its worker at once, mid-campaign
    proc = _start_and_wait(argv, env, db, after_term + 1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    partial = _rows(db)
    assert after_term < partial < 12
    rerun = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    with sqlite3.connect(db) as con:
        n, distinct = con.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone()
    assert n == distinct == 12
    result = CampaignResult.load(out)
    assert len(result.table) == 12 and result.complete
    for key, row in result.rows.items():
        assert row["outcome"] != "error", row["message"]  # a stop is not the run's failure
        spec = result.run_spec(key)
        fresh = pinftc.simulate(result.scenario(key), spec.controller, gains=dict(spec.gains))
        _metrics_equal(row["metrics"], fresh.metrics().values)


def test_cli_report_and_replay(tmp_path: Path, capsys) -> None:
    f = _tiny(tmp_path, extra='"nominal.scale" = [0.95]\n')  # one level: never plotted
    out = tmp_path / "out"
    assert main(["campaign", str(f), "--out", str(out), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "8 runs recorded" in printed
    report = (out / "report.md").read_text()
    for section in (
        "## Outcomes per controller",
        "## Recovery rate per controller and fault kind",
        "| aftsmc |",
        "## The 10 worst runs",
        "## Campaign file",
        "## Versions",
    ):
        assert section in report
    assert "fault.kappa × fault.onset" in report or "fault.onset × fault.kappa" in report
    assert "nominal.scale ×" not in report and "× nominal.scale" not in report
    assert {p.name for p in (out / "figures").iterdir()} == {
        "heatmap-aftsmc.png",
        "heatmap-ctc.png",
        "worst-aftsmc.html",
        "worst-ctc.html",
    }
    assert report.count("pinftc campaign replay") == 8
    result = CampaignResult.load(out)
    failed = result.table["outcome"].isin(["degraded", "diverged"])
    assert not (failed & ~result.table["feasible"].astype(bool)).any()  # none infeasible
    recovery = report.split("## Recovery rate")[1].split("\n## ")[0]
    if failed.any():
        assert "No failed (degraded or diverged) run is infeasible" in recovery
    else:
        assert "No run failed (degraded or diverged)." in recovery
    assert "not controller failures" not in recovery
    key = result.table.key.iloc[0]
    assert main(["campaign", "replay", str(out), key[:8], "--out", str(tmp_path / "r")]) == 0
    controller = result.run_spec(key).controller
    replayed = pinftc.Result.load(tmp_path / "r" / "runs" / controller)
    _metrics_equal(result.rows[key]["metrics"], replayed.metrics().values)
    assert (tmp_path / "r" / "viewer" / f"{controller}.html").is_file()
    assert any((tmp_path / "r" / "figures").glob("*.png"))
    assert main(["campaign", "replay", str(out), "ffff"]) == 2
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    assert main(["campaign", str(f), "--out", str(tmp_path / "busy"), "-q"]) == 2
    assert sorted(p.name for p in (tmp_path / "busy").iterdir()) == ["notes.txt"]


def test_store_one_writer_and_no_duplicates(tmp_path: Path) -> None:
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import Store

    spec = RunSpec.make({"name": "x"}, "ctc", {"kp": 1.0}, {"fault.kappa": 0.1})
    with Store(tmp_path / "c") as store:
        with pytest.raises(pinftc.errors.OutputError, match="another campaign"):
            Store(tmp_path / "c")
        assert store.add(spec, RunRecord(spec.key, "recovered", {"rms_e1": float("nan")}, 1.0))
        assert not store.add(spec, RunRecord(spec.key, "degraded", {}, 2.0))  # key present
        assert len(store) == 1
        (row,) = store.rows()
        assert row["outcome"] == "recovered" and np.isnan(row["metrics"]["rms_e1"])
        assert store.spec(spec.key[:6]) == spec
    with Store(tmp_path / "c") as again:  # the lock went with the first writer
        assert again.keys() == {spec.key}


FEASIBILITY = """\
name = "feasibility"
duration = 0.5
step = 1e-3
controllers = ["aftsmc", "ctc"]
saturation = "urdf"
[base]
robot = {{ urdf = "{urdf}" }}
initial = {{ q = [0.05, 0.0] }}
reference = {{ kind = "sinusoid", amplitude = [0.1, 0.1], frequency = [2.0, 3.0] }}
faults = [{{ kind = "loss_of_effectiveness", joints = ["joint1"], onset = 0.1, kappa = 0.5 }}]
[base.controllers.aftsmc]
preset = "paper"
[axes]
"fault.kind" = ["loss_of_effectiveness", "float"]   # float on joint1 under gravity: infeasible
[criteria]
band = 0.05
hold = 0.2
"""


def test_feasibility_columns_match_the_check_and_the_report_marks_infeasible_runs(
    tmp_path: Path,
) -> None:
    from pinftc.campaign.report import INFEASIBLE_NOTE, write_report
    from pinftc.campaign.table import FEASIBILITY_COLUMNS

    f = tmp_path / "feasibility.toml"
    f.write_text(FEASIBILITY.format(urdf=TWO_LINK))
    campaign = Campaign.from_file(f)
    verdicts = {}
    for run in campaign.runs():  # the check alone, before any run: one level is infeasible
        scenario, _ = run.build()
        verdicts[run.key] = pinftc.feasibility(scenario).feasible
    assert sorted(verdicts.values()) == [False, False, True, True]
    result = campaign.run(tmp_path / "out", executor=SerialExecutor())
    table = result.table
    assert list(table.columns[-4:]) == list(FEASIBILITY_COLUMNS)
    for exported in (pd.read_parquet(tmp_path / "out" / "runs.parquet"), table):
        for row in exported.itertuples(index=False):
            check = pinftc.feasibility(result.scenario(row.key)).to_dict()
            assert bool(row.feasible) is check["feasible"] is verdicts[row.key]
            assert row.feasibility_joint == check["worst_joint"]
            assert row.feasibility_margin == check["worst_margin"]
            assert row.feasibility_margin_pct == check["worst_margin_percent"]
    csv = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert list(csv["feasible"]) == list(table["feasible"])
    infeasible = set(table.loc[~table["feasible"].astype(bool), "key"])
    assert len(infeasible) == 2
    assert set(table.loc[table["key"].isin(infeasible), "outcome"]) <= {"degraded", "diverged"}

    text = write_report(result, html=False).read_text()
    worst = text.split("## The 10 worst runs")[1].split("\n## ")[0]
    rows = [line for line in worst.splitlines() if line.startswith("| `")]
    assert len(rows) == 4
    for line in rows:
        key = line.split("`")[1]
        assert (INFEASIBLE_NOTE in line) is (key in infeasible), line
    recovery = text.split("## Recovery rate")[1].split("\n## ")[0]
    for c in ("aftsmc", "ctc"):
        (line,) = [x for x in recovery.splitlines() if x.startswith(f"| {c} |")]
        assert line.split(" | ")[-1].endswith("; 1 infeasible) |")  # the float column
        assert "infeasible" not in line.split(" | ")[1]  # loss of effectiveness: feasible
    assert "they are not controller failures" in recovery


def test_store_without_feasibility_columns_is_a_clear_error(tmp_path: Path) -> None:
    from pinftc.campaign.store import STORE_NAME, Store

    folder = tmp_path / "old"
    folder.mkdir()
    db = sqlite3.connect(folder / STORE_NAME)
    db.execute(
        "CREATE TABLE runs (key TEXT PRIMARY KEY, controller TEXT NOT NULL, spec TEXT NOT NULL, "
        "outcome TEXT NOT NULL, message TEXT NOT NULL, metrics TEXT NOT NULL, final_error REAL, "
        "t_recover REAL, wall_s REAL, finished_at REAL NOT NULL)"
    )
    db.commit()
    db.close()
    for lock in (False, True):
        with pytest.raises(
            pinftc.errors.OutputError, match="no column feasible, feasibility_joint"
        ):
            Store(folder, lock=lock)
    with pytest.raises(pinftc.errors.OutputError, match="older pinftc"):
        CampaignResult.load(folder)


def test_store_refuses_a_bad_feasible_cell(tmp_path: Path) -> None:
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import Store

    spec = RunSpec.make({"name": "x"}, "ctc", {"kp": 1.0}, {"fault.kappa": 0.1})
    with Store(tmp_path / "c") as store:
        store.add(
            spec,
            RunRecord(
                spec.key,
                "degraded",
                {},
                1.0,
                feasible=False,
                feasibility_joint="joint1",
                feasibility_margin=-2.0,
            ),
        )
        (row,) = store.rows()
        assert row["feasible"] is False and row["feasibility_joint"] == "joint1"
        assert row["feasibility_margin"] == -2.0 and np.isnan(row["feasibility_margin_pct"])
        store.db.execute("UPDATE runs SET feasible = 2")
        with pytest.raises(pinftc.errors.OutputError, match="feasible must be 0, 1 or NULL"):
            list(store.rows())
