"""Outcomes that read right (S28): the speed bound from the model's velocity limits and
``not_converged`` for runs that had not converged before the first fault; checked on
constructed signals and real runs against truths computed here from the logs and the URDF."""

from __future__ import annotations

import dataclasses
import json
import math
import sqlite3
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.cli import main
from pinftc.commands.run import exit_code
from pinftc.outcome import OUTCOMES, Criteria, judge


def _grid(duration: float, h: float = 1e-3) -> np.ndarray:
    return np.arange(0.0, duration + h / 2, h)


# ----------------------------------------------------------------------------- speed bound
def test_ur5e_like_run_far_off_at_250_rad_s_is_diverged_not_degraded() -> None:
    # issue 21: 47 rad off, 250 rad/s on every joint, limit pi rad/s: was "degraded"
    t = _grid(2.0)
    e1 = np.full((t.size, 6), 47.0)
    v = np.full((t.size, 6), 250.0)
    limit = np.full(6, math.pi)
    assert judge(t, e1, fault_onset=1.0).kind != "diverged"  # without the limits: old rule
    out = judge(t, e1, fault_onset=1.0, v=v, velocity_limit=limit, joint_names=tuple("abcdef"))
    assert out.kind == "diverged"
    assert "'a'" in out.message and "250 rad/s" in out.message and "3.142 rad/s" in out.message


def test_speed_bound_is_the_stated_multiple_of_each_joints_limit() -> None:
    t = _grid(1.0)
    e1 = np.zeros((t.size, 3))
    limit = np.array([2.0, 1.0, math.inf])  # the third joint states no limit
    v = np.zeros((t.size, 3))
    v[500, 1] = 10.0 * 1.0 * (1 + 1e-12)  # just over 10 x joint 2's limit, at t = 0.5 s
    v[:, 2] = 1e6  # unbounded joint: never counts
    out = judge(t, e1, v=v, velocity_limit=limit)
    assert out.kind == "diverged" and "t = 0.5 s" in out.message and "'joint 1'" in out.message
    v[500, 1] = 10.0  # exactly at the bound: inside
    assert judge(t, e1, v=v, velocity_limit=limit).kind == "recovered"
    strict = Criteria(velocity_factor=4.9)  # 10 rad/s on joint 2 > 4.9 x 1 rad/s
    assert judge(t, e1, v=v, velocity_limit=limit, criteria=strict).kind == "diverged"
    zero = np.array([0.0, 0.0, 0.0])  # a URDF velocity of 0 means "no limit"
    assert judge(t, e1, v=v, velocity_limit=zero).kind == "recovered"


def test_real_run_beyond_its_urdf_velocity_limits_is_diverged(tmp_path: Path) -> None:
    s = pinftc.paper_scenario(duration=0.3, step=1e-3)
    r = pinftc.simulate(s, "aftsmc", gains=pinftc.AFTSMCGains.paper())
    # the limits come from the URDF itself, read here with a plain XML parser
    urdf = ET.parse(pinftc.load_robot("two_link").urdf_path).getroot()
    limits = {
        j.get("name"): float(j.find("limit").get("velocity"))
        for j in urdf.iter("joint")
        if j.find("limit") is not None
    }
    assert r.velocity_limit is not None
    assert r.velocity_limit.tolist() == [limits[n] for n in r.joint_names]
    peak = np.max(np.abs(r.v), axis=0) / r.velocity_limit  # multiples of the limit reached
    assert r.outcome().kind != "diverged" and np.all(peak < 10.0)
    factor = 0.5 * float(np.max(peak))
    tight = dataclasses.replace(r.outcome().criteria, velocity_factor=factor)
    out = r.outcome(tight)
    assert out.kind == "diverged" and "velocity limit" in out.message
    assert r.outcome(dataclasses.replace(tight, velocity_factor=1.01 * np.max(peak))).kind != (
        "diverged"
    )
    # saved and loaded, the limits (and so the outcome) survive; an older file has none
    r.save(tmp_path / "run")
    back = pinftc.Result.load(tmp_path / "run")
    assert back.velocity_limit.tolist() == r.velocity_limit.tolist()
    assert back.outcome(tight).kind == "diverged"
    meta = json.loads((tmp_path / "run.json").read_text())
    del meta["velocity_limit"]
    (tmp_path / "run.json").write_text(json.dumps(meta))
    assert pinftc.Result.load(tmp_path / "run").outcome(tight).kind != "diverged"
    meta["velocity_limit"] = ["fast", 1.0]
    (tmp_path / "run.json").write_text(json.dumps(meta))
    with pytest.raises(
        pinftc.errors.ResultFileError, match="velocity_limit must be a list of numbers"
    ):
        pinftc.Result.load(tmp_path / "run")


@pytest.mark.parametrize("bad", [0.0, -2.0, math.nan, math.inf, "10"])
def test_velocity_factor_is_validated(bad) -> None:
    with pytest.raises(pinftc.errors.ParameterError, match="criteria.velocity_factor"):
        Criteria(velocity_factor=bad)


def test_default_factor_leaves_the_scenario_dict_and_run_keys_as_before() -> None:
    assert Criteria().to_dict() == {"band": 0.01, "hold": 1.0}
    assert Criteria(velocity_factor=3.0).to_dict() == {
        "band": 0.01,
        "hold": 1.0,
        "velocity_factor": 3.0,
    }
    s = pinftc.paper_scenario(duration=0.3)
    assert s.to_dict()["criteria"] == {"band": 0.01, "hold": 1.0}


SCENARIO = """
name = "rules"
duration = 0.1
step = 1e-3
[robot]
name = "two_link"
[initial]
q = {q0}
[[faults]]
kind = "loss_of_effectiveness"
joints = "all"
onset = 0.01
kappa = 0.3
[controllers.aftsmc]
preset = "paper"
[criteria]
band = 0.01
hold = 0.05
{extra}
"""


def test_scenario_file_criteria_take_velocity_factor(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent(SCENARIO.format(q0="[0.6, 0.5]", extra="velocity_factor = 3")))
    assert pinftc.load_scenario_file(f).scenario.criteria.velocity_factor == 3.0
    f.write_text(textwrap.dedent(SCENARIO.format(q0="[0.6, 0.5]", extra="velocity_factor = 0")))
    with pytest.raises(pinftc.errors.ScenarioError, match="criteria.velocity_factor"):
        pinftc.load_scenario_file(f)


# ----------------------------------------------------------------------------- not_converged
def test_not_converged_when_outside_the_band_as_the_fault_strikes() -> None:
    t = _grid(4.0)
    late = 0.05 * np.ones_like(t)  # never back in the band after the fault
    tracking = np.where(t < 2.0, 0.001, late)  # in the band before the fault at 2 s
    drifting = np.where(t < 2.0, 0.022, late)  # issue 21: 0.022 rad off before the fault
    assert judge(t, tracking[:, None], fault_onset=2.0).kind == "degraded"
    assert judge(t, drifting[:, None], fault_onset=2.0).kind == "not_converged"
    # entered the band earlier but left it again before the fault: not converged either
    left = np.where(t < 1.0, 0.0, drifting)
    assert judge(t, left[:, None], fault_onset=2.0).kind == "not_converged"
    # ending inside the band is recovered whatever came before
    ok = np.where(t < 3.0, drifting, 0.001)
    assert judge(t, ok[:, None], fault_onset=2.0).kind == "recovered"
    # no sample before the onset (a fault from the start), or no fault in the run: degraded
    assert judge(t, drifting[:, None], fault_onset=0.0).kind == "degraded"
    assert judge(t, drifting[:, None], fault_onset=9.0).kind == "degraded"
    assert judge(t, drifting[:, None]).kind == "degraded"
    assert OUTCOMES.index("not_converged") == 2


def test_fault_at_10_ms_before_the_controller_can_converge_is_not_converged(
    tmp_path: Path, capsys
) -> None:
    f = tmp_path / "s.toml"
    # 0.6 rad off at t = 0, fault at 0.01 s: the error at the onset is still ~0.6 rad
    f.write_text(textwrap.dedent(SCENARIO.format(q0="[0.6, 0.5]", extra="")))
    sf = pinftc.load_scenario_file(f)
    r = pinftc.simulate(sf.scenario, "aftsmc", gains=pinftc.AFTSMCGains.paper())
    err = np.max(np.abs(r.e1), axis=1)
    assert err[np.flatnonzero(r.t < 0.01)[-1]] > 0.01  # outside the band at the onset
    assert np.max(err[r.t >= r.t[-1] - 0.05]) > 0.01  # and failed in the final window
    assert r.outcome().kind == "not_converged"
    assert r.metadata()["outcome"]["outcome"] == "not_converged"
    argv = ["run", str(f), "--out", str(tmp_path / "o"), "--no-html", "-q"]
    assert main(argv) == 3 and "not_converged" in capsys.readouterr().out
    # the same fault on an arm that starts on its reference: a failure of the fault's
    f.write_text(textwrap.dedent(SCENARIO.format(q0='"reference"', extra="")))
    s = pinftc.load_scenario_file(f).scenario
    calm = pinftc.simulate(s, "aftsmc", gains=pinftc.AFTSMCGains.paper())
    e = np.max(np.abs(calm.e1), axis=1)
    band = 2.0 * e[np.flatnonzero(calm.t < 0.01)[-1]]  # inside this band at the onset
    assert np.max(e[calm.t >= calm.t[-1] - 0.05]) > band  # and outside it at the end
    assert calm.outcome(dataclasses.replace(s.criteria, band=band)).kind == "degraded"


def test_exit_code_counts_not_converged_as_a_failed_run() -> None:
    assert exit_code(["recovered", "not_converged"]) == 3
    assert exit_code(["not_converged", "diverged"]) == 1
    assert exit_code(["not_converged"], no_fail=True) == 0


def test_campaign_criteria_take_velocity_factor() -> None:
    from pinftc.campaign.spec import parse_campaign

    doc = {
        "name": "c",
        "base": "paper-two-link",
        "axes": {"fault.kappa": [0.1, 0.2]},
        "criteria": {"velocity_factor": 4.0},
    }
    spec = parse_campaign(doc)
    assert spec.criteria == {"velocity_factor": 4.0}
    with pytest.raises(
        pinftc.errors.ScenarioError, match="allowed here: band, hold, velocity_factor"
    ):
        parse_campaign({**doc, "criteria": {"speed": 4.0}})


# ----------------------------------------------------------------------------- the store
def test_store_keeps_not_converged_and_refuses_an_unknown_outcome(tmp_path: Path) -> None:
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import Store

    spec = RunSpec.make({"name": "x"}, "ctc", {"kp": 1.0}, {"fault.kappa": 0.1})
    with Store(tmp_path / "c") as store:
        store.add(spec, RunRecord(spec.key, "not_converged", {}, 1.0, final_error=0.02))
        (row,) = store.rows()
        assert row["outcome"] == "not_converged"
        store.db.execute("UPDATE runs SET outcome = 'exploded'")
        with pytest.raises(
            pinftc.errors.OutputError, match="outcome in .*not_converged.*'exploded'"
        ):
            list(store.rows())
    # a store written before not_converged existed: its rows read as they are
    db = sqlite3.connect(tmp_path / "c" / "campaign.sqlite")
    db.execute("UPDATE runs SET outcome = 'degraded'")
    db.commit()
    db.close()
    with Store(tmp_path / "c", lock=False) as store:
        assert [r["outcome"] for r in store.rows()] == ["degraded"]


def test_tuning_counts_a_run_beyond_the_speed_bound_as_diverged() -> None:
    from pinftc import tuning

    budget = tuning.ResolvedBudget(
        effort=((1500.0, 500.0),), chattering=(600.0,), band=(0.01,), window=(1,)
    )
    row = {
        "status": "completed",  # the simulator did not stop it: only (S28)'s speed bound did
        "outcome": "diverged",
        "peak_u1": 750.0,
        "peak_u2": 100.0,
        "chattering_index": 300.0,
        "final_error": 0.002,  # inside the band at the end
        "post_fault_peak_e1": 4e-4,
        "convergence_time_e1": 0.2,
        "fault_onset": 5.0,
        "step": 5e-4,
        "duration": 10.0,
    }
    _, cons = tuning.trial_terms([row], budget)
    assert min(cons.values()) > 0  # violates every constraint, as a stopped run does
    _, ok = tuning.trial_terms([{**row, "outcome": "recovered"}], budget)
    assert ok["recovered"] < 0


def test_campaign_run_records_not_converged(tmp_path: Path) -> None:
    from pinftc.campaign.runs import RunSpec, execute

    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent(SCENARIO.format(q0="[0.6, 0.5]", extra="")))
    scenario = pinftc.load_scenario_file(f).scenario
    spec = RunSpec.make(scenario.to_dict(), "aftsmc", pinftc.AFTSMCGains.paper().to_dict())
    (record,) = execute(spec)
    assert record.outcome == "not_converged" and record.final_error > 0.01
