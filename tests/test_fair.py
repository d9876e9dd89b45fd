"""``pinftc reproduce --gains fair``: the shipped fair presets and the fair-comparison table."""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc import reproduce as rp
from pinftc import tuning
from pinftc.errors import ParameterError


def _fair(name: str) -> pinftc.controllers.Gains:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pinftc.PinftcWarning)
        return pinftc.CONTROLLERS[name].gains_type.fair()  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", tuning.FAIR.controllers)
def test_shipped_fair_preset_meets_what_its_docstring_says(name: str) -> None:
    """Rerun each preset on the paper scenario and judge it from the arrays directly."""
    gains_type = pinftc.CONTROLLERS[name].gains_type
    doc = gains_type.fair.__doc__ or ""
    assert tuning.FAIR.command(name) in " ".join(doc.split())  # the command that made it
    scenario = pinftc.paper_scenario()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pinftc.PinftcWarning)
        result = pinftc.simulate(scenario, name, gains=_fair(name))
    t, tau, e1 = result.t, result.tau, result.e1
    peak_ok = bool(np.all(np.max(np.abs(tau), axis=0) <= np.array([1500.0, 500.0])))
    chattering = np.max(np.sum(np.abs(np.diff(tau, axis=0)), axis=0)) / (t[-1] - t[0])
    recovered = bool(np.max(np.abs(e1[t >= t[-1] - 1.0])) <= 0.01)
    feasible = peak_ok and chattering <= 2000.0 and recovered
    claimed = "Within the fair budget" in doc
    assert feasible == claimed, (peak_ok, chattering, recovered)
    # the chattering index the docstring states, to its 4 significant digits
    stated = re.search(r"chattering index ([0-9.e+]+) N m/s", " ".join(doc.split()))
    assert stated and float(stated.group(1)) == pytest.approx(chattering, rel=1e-3)


def test_tuned_aftsmc_gains_are_the_fair_procedure_applied_to_aftsmc() -> None:
    assert pinftc.AFTSMCGains.tuned() == _fair("aftsmc")


def test_fair_presets_run_as_their_own_runs_with_a_table(tmp_path: Path) -> None:
    summary = rp.reproduce(
        tmp_path / "o",
        gains="fair",
        duration=1.5,
        fault_onset=0.75,
        experiments=["paper"],
        controllers=["ctc"],
        html=False,
        figures=False,
    )
    assert summary.controllers == ["ctc", *[f"{n}-fair" for n in tuning.FAIR.controllers]]
    assert summary.fair is not None and summary.fair.source == "presets"
    for name in tuning.FAIR.controllers:
        run = summary.runs["paper"][f"{name}-fair"].result
        assert run.controller["gains"] == _fair(name).to_dict()
    report = (tmp_path / "o" / "report.md").read_text()
    assert "## Fair comparison" in report
    assert f"seed {tuning.FAIR.seed}, {tuning.FAIR.trials} trials per controller" in report
    assert "chattering index <= 2000 N m/s" in report
    with pytest.raises(ParameterError, match="retune"):
        rp.reproduce(tmp_path / "p", gains="paper", retune=True)


def test_retune_searches_and_runs_what_it_found_and_names_the_winners(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(rp, "FAIR", tuning.FairProcedure(controllers=("ctc", "smc")))
    summary = rp.reproduce(
        tmp_path / "o",
        gains="fair",
        retune=True,
        trials=3,
        duration=1.5,
        fault_onset=0.75,
        experiments=["paper"],
        controllers=["ctc"],
        html=False,
        figures=False,
    )
    out = tmp_path / "o"
    assert summary.fair is not None and summary.fair.source == "retuned"
    scenario = summary.scenarios["paper"]
    for name in ("ctc", "smc"):
        found = json.loads((out / "tune" / name / "summary.json").read_text())
        assert found["trials"] == 3
        run = summary.runs["paper"][f"{name}-fair"].result
        assert run.controller["gains"] == found["gains"]
        # the judgement of the run, from its arrays
        cons = summary.fair.constraints["paper"][name]
        peaks = np.max(np.abs(run.tau), axis=0)
        assert cons["effort"] == pytest.approx(np.max(peaks / [1500.0, 500.0]) - 1, rel=1e-12)
        # Result.outcome's rule: the whole last window of the run, which here (1.5 s run,
        # 1 s window, onset 0.75 s) reaches back before the fault onset
        start = run.t[-1] - scenario.metrics.window
        assert start < run.fault_onset
        last = np.max(np.abs(run.e1[run.t >= start]))
        assert cons["recovered"] == pytest.approx(last / 0.01 - 1, rel=1e-12)
    report = (out / "report.md").read_text()
    assert "seed 0, 3 trials per controller" in report
    metrics = json.loads((out / "metrics.json").read_text())["paper"]
    within = [n for n in ("ctc", "smc") if max(summary.fair.constraints["paper"][n].values()) <= 0]
    # trial 0 is each controller's default gains; the boundary-layer SMC's meet this budget
    assert "smc" in within
    line = next(ln for ln in report.splitlines() if ln.startswith("* convergence time e2 [s]:"))
    times = {n: metrics[f"{n}-fair"]["convergence_time_e2"] for n in within}
    times = {n: v for n, v in times.items() if v is not None and math.isfinite(v)}
    assert f"`{min(times, key=times.__getitem__)}`" in line.split(";")[0]


def test_scenario_files_take_the_fair_preset(tmp_path: Path) -> None:
    from pinftc.scenario_file import resolve_scenario_path

    text = resolve_scenario_path("paper-two-link").read_text()
    text = text.replace('preset = "paper"', 'preset = "fair"')
    text += '\n[controllers.ref27]\npreset = "fair"\ngains = { k_r = 0.5 }\n'
    path = tmp_path / "fair.toml"
    path.write_text(text)
    sf = pinftc.load_scenario_file(path)
    assert sf.controller("aftsmc").gains == _fair("aftsmc")
    expected = {**_fair("ref27").to_dict(), "k_r": 0.5}
    assert sf.controller("ref27").gains.to_dict() == expected
