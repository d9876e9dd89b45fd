"""Run outcomes (pinftc.outcome): the recovered/degraded/diverged rule on known signals,
``Result.outcome`` on real runs, the ``[criteria]`` table and ``pinftc run``'s exit codes."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.cli import main
from pinftc.outcome import Criteria, judge


def _grid(duration: float = 10.0, h: float = 1e-3) -> np.ndarray:
    return np.arange(0.0, duration + h / 2, h)


def test_exponential_decay_recovers_at_the_closed_form_crossing() -> None:
    t = _grid()
    e1 = np.column_stack([0.5 * np.exp(-(t - 2.0).clip(0)), np.zeros_like(t)])  # fault at 2 s
    out = judge(t, e1, fault_onset=2.0, criteria=Criteria(band=0.01, hold=1.0))
    assert out.kind == "recovered"
    crossing = 2.0 + math.log(0.5 / 0.01)  # 0.5 e^{-(t-2)} = 0.01
    assert crossing <= out.t_recover < crossing + 1e-3 + 1e-12
    assert out.final_error == pytest.approx(0.5 * math.exp(-(t[-1] - 1.0 - 2.0)), rel=1e-12)


def test_entering_the_band_inside_the_hold_window_is_degraded() -> None:
    t = _grid()
    # crosses the band at 9.5 s: inside the band at the end, but not for the last 1 s
    # (tracking before the fault at 1 s: a run outside the band then is not_converged)
    e1 = np.where(t < 1.0, 0.0, 0.01 * np.exp(-(t - 9.5)))[:, None]
    out = judge(t, e1, fault_onset=1.0, criteria=Criteria(band=0.01, hold=1.0))
    assert out.kind == "degraded"
    assert 9.5 <= out.t_recover < 9.5 + 1e-3 + 1e-12  # it did come back, too late
    assert out.final_error == pytest.approx(0.01 * math.exp(0.5), rel=1e-3)  # e1(T - 1 s)
    assert judge(t, e1, fault_onset=1.0, criteria=Criteria(band=0.01, hold=0.4)).kind == (
        "recovered"
    )


def test_no_fault_is_judged_on_the_final_window_and_constant_offset_is_degraded() -> None:
    t = _grid(3.0)
    e1 = np.full((t.size, 2), 0.02)
    out = judge(t, e1, criteria=Criteria(band=0.01))
    assert out.kind == "degraded" and out.final_error == 0.02 and math.isnan(out.t_recover)
    assert judge(t, e1, criteria=Criteria(band=0.03)).kind == "recovered"
    # without a fault t_recover counts from the start of the run
    assert judge(t, e1, criteria=Criteria(band=0.03)).t_recover == 0.0


def test_diverged_and_non_finite() -> None:
    t = _grid(1.0)
    e1 = np.zeros((t.size, 1))
    assert judge(t, e1, status="diverged", message="boom").kind == "diverged"
    e1[-1] = np.nan
    assert judge(t, e1).kind == "diverged"


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True, "0.01"])
def test_criteria_are_validated(bad) -> None:
    with pytest.raises(pinftc.errors.ParameterError, match="criteria.band"):
        Criteria(band=bad)


def test_result_outcome_uses_the_scenario_criteria() -> None:
    s = pinftc.paper_scenario(duration=0.5, step=1e-3)
    r = pinftc.simulate(s, "aftsmc", gains=pinftc.AFTSMCGains.paper())
    worst = float(np.max(np.abs(r.e1[r.t >= r.t[-1] - 1.0])))  # the whole 0.5 s run
    assert r.outcome().kind == ("recovered" if worst <= 0.01 else "degraded")
    assert r.outcome(Criteria(band=worst * 1.0001)).kind == "recovered"
    assert r.outcome(Criteria(band=worst * 0.9999)).kind == "degraded"
    assert r.metadata()["outcome"]["outcome"] == r.outcome().kind


SCENARIO = """
name = "outcome-cli"
duration = 0.5
step = 1e-3
[robot]
name = "two_link"
[initial]
q = [0.6, 0.5]
[[faults]]
kind = "loss_of_effectiveness"
joints = "all"
onset = 0.2
kappa = 0.3
[controllers.aftsmc]
preset = "paper"
[criteria]
band = {band}
hold = 0.2
"""


@pytest.mark.parametrize(
    ("band", "no_fail", "rc"), [(1e-9, False, 3), (1e-9, True, 0), (5.0, False, 0)]
)
def test_pinftc_run_exit_codes(tmp_path: Path, capsys, band, no_fail, rc) -> None:
    f = tmp_path / "s.toml"
    f.write_text(textwrap.dedent(SCENARIO.format(band=band)))
    argv = ["run", str(f), "--out", str(tmp_path / "o"), "--no-html", "-q"]
    assert main(argv + (["--no-fail"] if no_fail else [])) == rc
    # a 1e-9 rad band is out of reach before the fault too: not converged (S28)
    kind = "not_converged" if band < 1 else "recovered"
    assert kind in capsys.readouterr().out


def test_bad_criteria_table_is_reported(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SCENARIO.format(band=-1).replace("hold = 0.2", "hold = 0.2\nwindow = 3"))
    with pytest.raises(pinftc.errors.ScenarioError) as exc:
        pinftc.load_scenario_file(f)
    text = str(exc.value)
    assert "criteria.band must be > 0" in text and "criteria.window is not a known key" in text
