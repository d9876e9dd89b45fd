"""pinftc.tuning and ``pinftc tune``: the budget, the objective, reproducibility, resumption.

Every search here is tiny (a 1.5 s two-link scenario at h = 1e-3, 3-8 trials, mostly
computed torque, whose runs take a few milliseconds).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc import tuning
from pinftc.errors import OutputError, ParameterError, UnknownControllerError

TINY = """\
name = "tiny"
duration = 1.5
step = 1e-3
integrator = "bs3"
saturation = "none"

[robot]
name = "two_link"
gravity = 9.8

[nominal]
scale = 0.98

[reference]
kind = "sinusoid"
amplitude = [1.0, 1.0]
frequency = [2.0, 3.0]
phase = [0.0, 1.5707963267948966]
offset = [0.0, 0.0]

[initial]
q = [0.5, 0.5]
v = [0.0, 0.0]

[disturbance]
kind = "sinusoid"
amplitude = [2.0, 4.0]
frequency = 3.141592653589793

[[faults]]
kind = "loss_of_effectiveness"
joints = "all"
onset = 0.75
rate = 10.0
kappa = 0.3

[metrics]
band_e1 = 0.01
band_e2 = 0.05
window = 0.25
"""


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _params(out: Path) -> list[tuple[int, dict[str, float], float]]:
    import optuna

    study = optuna.load_study(study_name="pinftc-tune", storage=f"sqlite:///{out / 'study.db'}")
    return [(t.number, t.params, t.value) for t in study.get_trials() if t.state.name == "COMPLETE"]


# --------------------------------------------------------------------------- pure parts
def test_recovery_time_of_an_exponential_decay_is_tau_ln_a_over_band() -> None:
    h, onset, tau, a, band = 1e-3, 1.0, 0.05, 0.2, 0.01
    t = np.arange(0.0, 2.0 + h / 2, h)
    e = np.where(t < onset, 0.5, a * np.exp(-(t - onset) / tau))
    e1 = np.column_stack([e, -0.5 * e])
    exact = tau * math.log(a / band)  # 0.1498 s
    got = tuning.recovery_time(t, e1, onset, band)
    assert exact <= got < exact + h + 1e-12  # the first sample inside the band
    assert tuning.recovery_time(t, np.zeros_like(e1), onset, band) == 0.0
    growing = np.column_stack([np.where(t < onset, 0.0, t - onset)] * 2)
    assert math.isnan(tuning.recovery_time(t, growing, onset, band))  # leaves and never returns


def test_pareto_mask_keeps_exactly_the_non_dominated_points() -> None:
    pts = np.array([[1, 5, 1], [2, 2, 2], [3, 3, 3], [5, 1, 1], [1, 5, 1], [2, 2, 1.5]])
    # [2,2,2] is dominated by [2,2,1.5]; [3,3,3] by both; duplicates do not dominate each other
    assert tuning.pareto_mask(pts).tolist() == [True, False, False, True, True, True]


def _row(**kw: float) -> dict[str, float | str]:
    row: dict[str, float | str] = {
        "status": "completed",
        "peak_u1": 750.0,
        "peak_u2": 100.0,
        "chattering_index": 300.0,
        "post_fault_steady_state_error_e1": 0.002,
        "final_error": 0.002,  # Result.outcome's, over the same last window
        "post_fault_peak_e1": 4e-4,
        "convergence_time_e1": 0.2,
        "fault_onset": 5.0,
        "step": 5e-4,
        "duration": 10.0,
    }
    row.update(kw)
    return row


def test_trial_terms_objective_and_constraints_in_closed_form() -> None:
    budget = tuning.ResolvedBudget(
        effort=((1500.0, 500.0),) * 2, chattering=(600.0, 400.0), band=(0.01,) * 2, window=(1,) * 2
    )
    rows = [_row(), _row(peak_u2=600.0, convergence_time_e1=0.05, post_fault_peak_e1=1e-6)]
    value, cons = tuning.trial_terms(rows, budget)
    # score = geometric mean of 0.2 s * 4e-4/1e-4 and 0.05 s * 1 (error below the floor)
    assert math.exp(value) == pytest.approx(math.sqrt(0.2 * 4 * 0.05), rel=1e-12)
    assert cons["effort"] == pytest.approx(600 / 500 - 1)  # joint 2 of scenario 2
    assert cons["chattering"] == pytest.approx(300 / 400 - 1)
    assert cons["recovered"] == pytest.approx(0.002 / 0.01 - 1)
    assert cons["converged"] == 0.0
    # never converged: charged the whole pre-fault time and counted
    value, cons = tuning.trial_terms([_row(convergence_time_e1=math.nan)], budget)
    assert math.exp(value) == pytest.approx(5.0 * 4, rel=1e-12) and cons["converged"] == 1.0
    # a diverged run violates everything, whatever its other numbers
    _, cons = tuning.trial_terms([_row(status="diverged")], budget)
    assert min(cons.values()) > 0


def test_budget_parse_and_errors() -> None:
    b = tuning.Budget.parse(["effort=100,50", "chattering=3x", "band=0.02"])
    assert b == tuning.Budget(effort=(100.0, 50.0), chattering_factor=3.0, band=0.02)
    assert tuning.Budget.parse(["effort=urdf", "chattering=2000"]).chattering == 2000.0
    for bad in (["effort=-1"], ["chattering=abc"], ["speed=3"], ["band"], ["chattering=0"]):
        with pytest.raises(ParameterError) as exc:
            tuning.Budget.parse(bad)
        assert "budget" in str(exc.value)


def test_every_controller_declares_a_valid_search_space_its_gains_accept() -> None:
    for name, cls in pinftc.CONTROLLERS.items():
        space = cls.gains_type.search_space
        assert space, name
        assert set(space) <= set(cls.gains_type.field_names()), name
        for corner in ("low", "high"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", pinftc.PinftcWarning)  # AFTSMC's λ = 0.9
                cls.gains_type(**{k: getattr(r, corner) for k, r in space.items()})
    with pytest.raises(pinftc.errors.GainError):
        pinftc.controllers.SearchRange(0.0, 1.0)


# --------------------------------------------------------------------------- searches
def test_search_is_seeded_the_same_for_any_worker_count_and_meets_its_budget(
    tiny: Path, tmp_path: Path
) -> None:
    one = tuning.tune(tiny, "smc", trials=5, seed=7, out=tmp_path / "w1", figure=False)
    two = tuning.tune(tiny, "smc", trials=5, seed=7, out=tmp_path / "w2", workers=2, figure=False)
    tuning.tune(tiny, "smc", trials=5, seed=8, out=tmp_path / "s8", figure=False)
    p1, p2 = _params(tmp_path / "w1"), _params(tmp_path / "w2")
    assert p1 == p2 and len(p1) == 5
    assert one.gains == two.gains and one.trials == 5
    # trial 0 is the starting gains (the class defaults); other seeds sample other points
    assert p1[0][1] == {"lam": 10.0, "k": 50.0, "phi": 0.05}
    p8 = _params(tmp_path / "s8")
    assert p8[0] == p1[0] and all(a[1] != b[1] for a, b in zip(p1[1:], p8[1:], strict=True))
    # the reported best meets its budget, checked on an independent rerun of its gains
    assert one.feasible
    sf = pinftc.load_scenario_file(tiny)
    result = pinftc.simulate(sf.scenario, "smc", gains=one.gains)
    tau, t, e1 = result.tau, result.t, result.e1
    assert np.all(np.max(np.abs(tau), axis=0) <= np.array([1500.0, 500.0]))
    base = pinftc.simulate(sf.scenario, "smc", gains=pinftc.controllers.BoundaryLayerSMCGains())
    chat = np.max(np.sum(np.abs(np.diff(tau, axis=0)), axis=0)) / (t[-1] - t[0])
    base_chat = np.max(np.sum(np.abs(np.diff(base.tau, axis=0)), axis=0)) / (t[-1] - t[0])
    assert chat <= 2.0 * base_chat
    assert one.budget.chattering[0] == pytest.approx(2.0 * base_chat, rel=1e-12)
    assert np.max(np.abs(e1[t >= t[-1] - 0.25])) <= 0.01
    assert one.score == pytest.approx(
        max(one.metrics[0]["convergence_time_e1"], 1e-3)
        * max(np.max(np.abs(e1[t >= 0.75])), 1e-4)
        / 1e-4,
        rel=1e-9,
    )


def test_best_toml_loads_back_as_the_best_gains(tiny: Path, tmp_path: Path) -> None:
    result = tuning.tune(tiny, "ref27", trials=3, seed=1, out=tmp_path / "o", figure=False)
    snippet = (tmp_path / "o" / "best.toml").read_text()
    assert snippet.startswith("# pinftc tune: best of 3 trials")
    combined = tmp_path / "with-best.toml"
    combined.write_text(TINY + "\n" + snippet)
    loaded = pinftc.load_scenario_file(combined).controller("ref27").gains
    assert loaded == result.gains
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["trials"] == 3 and summary["gains"] == result.gains.to_dict()


def test_no_feasible_trial_still_exits_0_and_says_infeasible(tiny: Path, tmp_path: Path) -> None:
    from pinftc import cli

    out = tmp_path / "o"
    argv = ["tune", str(tiny), "--controller", "ctc", "--trials", "3", "--out", str(out)]
    assert cli.main([*argv, "--budget", "chattering=1e-3"]) == 0
    text = (out / "best.toml").read_text()
    assert "INFEASIBLE: no trial met the budget" in text and "chattering +" in text
    assert json.loads((out / "summary.json").read_text())["feasible"] is False
    assert (out / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same folder with another search is refused, nothing overwritten
    before = (out / "best.toml").read_bytes()
    with pytest.raises(OutputError, match="different search"):
        tuning.tune(tiny, "ctc", trials=3, seed=5, out=out)
    assert (out / "best.toml").read_bytes() == before


def test_bad_arguments_are_typed_errors(tiny: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(UnknownControllerError):
        tuning.tune(tiny, "pid")
    with pytest.raises(ParameterError, match="trials"):
        tuning.tune(tiny, "ctc", trials=0)
    with pytest.raises(ParameterError, match="1 or 2 values"):
        tuning.tune(tiny, "ctc", trials=1, budget=tuning.Budget(effort=(1.0, 2.0, 3.0)))
    monkeypatch.setitem(sys.modules, "optuna", None)
    with pytest.raises(ParameterError, match=r"pip install 'pinftc\[tune\]'"):
        tuning.tune(tiny, "ctc", trials=1)


def test_kill_9_mid_study_then_rerun_resumes_without_losing_trials(
    tiny: Path, tmp_path: Path
) -> None:
    out, log = tmp_path / "o", tmp_path / "stderr.txt"
    cmd = [sys.executable, "-m", "pinftc.cli", "tune", str(tiny), "--controller", "ctc"]
    cmd += ["--trials", "30", "--seed", "2", "--out", str(out), "--no-figure"]
    with open(log, "w") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        deadline = time.monotonic() + 90
        try:  # one progress line per told trial: wait for the 4th, leaving the study alone
            while "(4/30)" not in log.read_text() and time.monotonic() < deadline:
                if proc.poll() is not None:
                    break
                time.sleep(0.02)
        finally:
            proc.kill()  # SIGKILL: no cleanup runs
            proc.wait(timeout=30)
    assert proc.returncode == -9, "the search ended before it could be killed: " + log.read_text()
    before = _params(out)
    assert 4 <= len(before) < 30
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=180, check=False)
    assert rerun.returncode == 0, rerun.stderr
    after = _params(out)
    assert len(after) == 30 and [n for n, _, _ in after] == list(range(30))
    assert after[: len(before)] == before  # completed trials survive unchanged
    # and they are the trials an uninterrupted search with that seed completes first
    fresh = tuning.tune(tiny, "ctc", trials=len(before), seed=2, out=tmp_path / "f", figure=False)
    assert fresh.trials == len(before) and _params(tmp_path / "f") == before


def _study(out: Path):  # type: ignore[no-untyped-def]
    import optuna

    return optuna.load_study(study_name="pinftc-tune", storage=f"sqlite:///{out / 'study.db'}")


def test_resume_after_a_kill_between_the_asks_of_a_batch_is_the_uninterrupted_search(
    tiny: Path, tmp_path: Path
) -> None:
    import optuna

    space = pinftc.controllers.ComputedTorqueGains.search_space
    dists = {
        k: optuna.distributions.FloatDistribution(r.low, r.high, log=r.log)
        for k, r in space.items()
    }
    # past TPE's 10 random start-up trials, so that trial 13 depends on trial 12 (running)
    tuning.tune(tiny, "ctc", trials=12, seed=4, out=tmp_path / "cut", figure=False)
    study = _study(tmp_path / "cut")
    # what a search of 14 trials had done when killed right after asking 12 of batch [12, 13]
    study.sampler = tuning._sampler(optuna, 4, 12)
    study.ask(dists)
    # ... and of batch [2, 3] in a second study, killed while trial 2 stored its parameters
    tuning.tune(tiny, "ctc", trials=2, seed=4, out=tmp_path / "half", figure=False)
    half = _study(tmp_path / "half")
    half.sampler = tuning._sampler(optuna, 4, 2)
    trial = half.ask()
    kp = trial.suggest_float("kp", space["kp"].low, space["kp"].high, log=True)
    tuning.tune(tiny, "ctc", trials=14, seed=4, out=tmp_path / "cut", figure=False)
    tuning.tune(tiny, "ctc", trials=4, seed=4, out=tmp_path / "half", figure=False)
    tuning.tune(tiny, "ctc", trials=14, seed=4, out=tmp_path / "whole", figure=False)
    whole = _params(tmp_path / "whole")
    assert _params(tmp_path / "cut") == whole
    resumed = _params(tmp_path / "half")
    assert [n for n, _, _ in resumed] == [0, 1, 2, 3] and resumed[2][1]["kp"] == kp
    assert all(set(p) == {"kp", "kd"} for _, p, _ in resumed)
    assert resumed[:2] == whole[:2]


def test_a_second_search_on_the_same_folder_is_refused_while_the_first_runs(
    tiny: Path, tmp_path: Path
) -> None:
    import fcntl

    out = tmp_path / "o"
    tuning.tune(tiny, "ctc", trials=1, out=out, figure=False)
    assert sorted(p.name for p in out.iterdir()) == [
        "best.toml", "study.db", "summary.json", "trials.csv"
    ]  # fmt: skip
    with open(out / "study.db", "ab") as held:  # what a running search holds
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(OutputError, match="another pinftc tune is using"):
            tuning.tune(tiny, "ctc", trials=2, out=out, figure=False)
    assert tuning.tune(tiny, "ctc", trials=2, out=out, figure=False).trials == 2


def test_best_toml_keeps_non_numeric_gains_of_the_start(tiny: Path, tmp_path: Path) -> None:
    start = pinftc.AFTSMCGains.paper()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pinftc.PinftcWarning)  # the paper's λ = 0.9
        start = type(start)(**{**start.to_dict(), "anti_windup": "conditional"})
    result = tuning.tune(tiny, "aftsmc", trials=1, start=start, out=tmp_path / "o", figure=False)
    snippet = (tmp_path / "o" / "best.toml").read_text()
    assert 'anti_windup = "conditional"' in snippet
    combined = tmp_path / "with-best.toml"
    combined.write_text(TINY + "\n" + snippet)
    assert pinftc.load_scenario_file(combined).controller("aftsmc").gains == result.gains


# --------------------------------------------------------------------------- executors, campaigns
@pytest.fixture
def cluster():  # type: ignore[no-untyped-def]
    import distributed

    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=40,
    ) as local:
        yield local


def test_trials_on_a_dask_local_cluster_are_the_serial_search(
    tiny: Path, tmp_path: Path, cluster
) -> None:  # type: ignore[no-untyped-def]
    serial = tuning.tune(tiny, "ctc", trials=4, seed=3, out=tmp_path / "s", figure=False)
    on_dask = tuning.tune(
        tiny, "ctc", trials=4, seed=3, out=tmp_path / "d", dask=cluster.scheduler_address,
        figure=False,
    )  # fmt: skip
    assert _params(tmp_path / "d") == _params(tmp_path / "s")
    assert (on_dask.trial, on_dask.gains, on_dask.score) == (
        serial.trial,
        serial.gains,
        serial.score,
    )


def test_a_campaign_is_the_set_of_its_runs_scenarios(tiny: Path, tmp_path: Path) -> None:
    from pinftc import cli

    campaign = tmp_path / "tiny-campaign.toml"
    campaign.write_text(
        f'name = "tiny-kappa"\nbase = "{tiny}"\ncontrollers = ["ctc", "smc"]\n'
        '[axes]\n"fault.kappa" = [0.3, 0.6]\n'
    )
    assert tuning.is_campaign(campaign) and not tuning.is_campaign(tiny)
    out = tmp_path / "c"
    argv = ["tune", str(campaign), "--controller", "ctc", "--trials", "3", "--seed", "1"]
    assert cli.main([*argv, "--out", str(out), "--no-figure"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["metrics"]) == 2  # the two kappa levels, each once (not per controller)
    # the same search as listing the two scenario files the campaign stands for
    files = []
    for kappa in ("0.3", "0.6"):
        path = tmp_path / f"tiny-{kappa}.toml"
        path.write_text(TINY.replace("kappa = 0.3", f"kappa = {kappa}"))
        files.append(path)
    listed = tuning.tune(files, "ctc", trials=3, seed=1, out=tmp_path / "f", figure=False)
    assert _params(out) == _params(tmp_path / "f")
    assert summary["gains"] == listed.gains.to_dict()
    ones = [m["peak_u1"] for m in summary["metrics"]]
    assert ones == pytest.approx([m["peak_u1"] for m in listed.metrics], rel=1e-12)


def test_a_lost_cluster_exits_1_with_one_line(
    tiny: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """As `pinftc campaign`: a lost Dask cluster is not bad input (2), it is exit 1."""
    from pinftc import cli
    from pinftc.errors import ClusterLostError

    def lost(*args, **kwargs):
        raise ClusterLostError("no Dask worker for 60 s; the finished trials are kept")

    monkeypatch.setattr(tuning, "tune", lost)
    argv = ["tune", str(tiny), "--controller", "ctc", "--out", str(tmp_path / "o")]
    assert cli.main([*argv, "--dask", "tcp://127.0.0.1:1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["pinftc tune: error: no Dask worker for 60 s; the finished trials are kept"]
