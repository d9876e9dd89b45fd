"""Detection (S25) and feasibility (S26) where users read them: the ``pinftc reproduce``
report and the ``pinftc run`` table.

The numbers shown must be the Result's own, and they must agree with independent
expectations: the detection rule re-applied by hand to the logged residual, and the
feasibility margin on the paper arm from the closed-form two-link torques (tests/_truths.py).
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
from _truths import closed_form

import pinftc
from pinftc import cli
from pinftc import reproduce as reproduce_module
from pinftc.reproduce import EXPERIMENTS, experiment_scenario, reproduce

ONSET, DURATION = 0.8, 1.6


@pytest.fixture(scope="module")
def summary(tmp_path_factory: pytest.TempPathFactory) -> reproduce_module.ReproduceSummary:
    out = tmp_path_factory.mktemp("det") / "out"
    return reproduce(
        out,
        experiments=["fault-rate-x10"],
        controllers=["aftsmc", "ctc"],
        duration=DURATION,
        fault_onset=ONSET,
        html=False,
        figures=False,
    )


def _section(text: str) -> str:
    start = text.index("## Fault detection and feasibility")
    return text[start : text.index("\n## ", start + 1)]


def _rows(section: str) -> dict[str, list[str]]:
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\| `([a-z0-9-]+)` \| (.*) \|$", line)
        if m:
            rows[m.group(1)] = [c.strip() for c in m.group(2).split(" | ")]
    return rows


def _number(cell: str) -> float:
    return math.nan if cell == "n/a" else (math.inf if cell == "never" else float(cell))


def _hand_detection(result: pinftc.Result) -> tuple[float, tuple[str, ...]]:
    """The (S25) rule re-applied: first sample after arming ending a run of `dwell` samples
    over θ on some joint; isolation: |r|/θ > 1 at the first such sample at/after the onset."""
    det = result.detection
    theta = np.asarray(det["threshold_used"])
    over = (np.abs(result.residual) > theta) & (result.t >= det["armed_from"])[:, None]
    hits = []
    for k in range(det["dwell"] - 1, len(result.t)):
        if np.any(np.all(over[k - det["dwell"] + 1 : k + 1], axis=0)):
            hits.append(k)
    if not hits:
        return math.nan, ()
    after = [k for k in hits if result.t[k] >= det["onset"]]
    k = after[0] if after else hits[0]
    names = result.joint_names
    isolated = tuple(names[i] for i in np.flatnonzero(np.abs(result.residual[k]) > theta))
    return float(result.t[hits[0]]), isolated


def test_report_shows_each_runs_own_detection(summary) -> None:
    text = (summary.out / "report.md").read_text()
    section = _section(text)
    assert "generalized-momentum observer (S25)" in section and "never feeds back" in section
    rows = _rows(section)
    assert set(rows) == {"aftsmc", "ctc"}
    for key, cells in rows.items():
        result = summary.runs["fault-rate-x10"][key].result
        metrics = result.metrics().values
        detected, delay, alarm, isolated, correct, threshold = cells
        assert _number(detected) == pytest.approx(result.detected_at, rel=5e-4)
        assert _number(delay) == pytest.approx(metrics["detection_delay"], rel=5e-4)
        assert alarm == ("yes" if metrics["false_alarm"] else "no")
        assert correct == ("yes" if metrics["isolation_correct"] else "no")
        assert isolated == (", ".join(f"`{j}`" for j in result.isolated_joints) or "none")
        shown = [float(x) for x in threshold.strip("[]").split(", ")]
        assert shown == pytest.approx(result.detection["threshold_used"], rel=5e-4)
        # independent: the rule applied by hand to the logged residual
        hand_at, hand_isolated = _hand_detection(result)
        assert result.detected_at == pytest.approx(hand_at, abs=1e-12)
        assert result.isolated_joints == hand_isolated
    # the fault (κ = 0.3, ι = 10 1/s, both joints) is seen after the onset, not before
    aftsmc = summary.runs["fault-rate-x10"]["aftsmc"].result
    assert ONSET <= aftsmc.detected_at < DURATION
    assert aftsmc.metrics().values["false_alarm"] == 0.0


def test_detector_does_not_change_the_run(summary) -> None:
    """The observer reads the log only: the run without it is bit-identical."""
    with_det = summary.runs["fault-rate-x10"]["aftsmc"].result
    scenario = dataclasses.replace(summary.scenarios["fault-rate-x10"], detector=None)
    without = pinftc.simulate(scenario, "aftsmc", gains=pinftc.AFTSMCGains.paper())
    np.testing.assert_array_equal(with_det.q, without.q)
    np.testing.assert_array_equal(with_det.tau, without.tau)


def _closed_form_margin(scenario: pinftc.Scenario, times: np.ndarray) -> np.ndarray:
    """(S26) on the paper arm from the closed form: min_t (1 − κ ω(t)) τ̄ − |τ_req| − max|τ_d|."""
    (fault,) = scenario.faults
    limits = np.array([1500.0, 500.0])  # urdf/two_link.urdf efforts
    d_max = np.array([2.0, 4.0])  # the paper's disturbance amplitudes
    margins = []
    for t in times:
        qd = np.array([math.sin(2 * t), math.cos(3 * t)])
        vd = np.array([2 * math.cos(2 * t), -3 * math.sin(3 * t)])
        ad = np.array([-4 * math.sin(2 * t), -9 * math.cos(3 * t)])
        mass, cv, grav = closed_form(qd, vd, 10.0, 1.0, 9.8)
        required = mass @ ad + cv + grav
        omega = 1 - math.exp(-fault.rate * (t - fault.onset)) if t >= fault.onset else 0.0
        margins.append((1 - fault.kappa * omega) * limits - np.abs(required) - d_max)
    return np.min(margins, axis=0)


def test_report_feasibility_matches_the_result_and_the_closed_form(summary) -> None:
    section = _section((summary.out / "report.md").read_text())
    result = summary.runs["fault-rate-x10"]["aftsmc"].result
    # saturation is off in the paper scenario: feasible with nothing to fall short of
    assert result.feasibility["feasible"] is True and result.feasibility["worst_margin"] is None
    assert "Feasibility of the run as simulated (S26): **feasible**, with no effort limits" in (
        section
    )
    m = re.search(r"worst joint `(\w+)` at t = ([\d.]+) s; margins `joint1` ([\d.]+) N m "
                  r"\(([\d.]+) %\), `joint2` ([\d.]+) N m \(([\d.]+) %\)", section)  # fmt: skip
    assert m is not None, section
    scenario = summary.scenarios["fault-rate-x10"]
    check = pinftc.feasibility(dataclasses.replace(scenario, saturation="urdf"))
    # the closed form on the check's sampling grid (every max(h, T/4000) s plus the onset)
    grid = np.union1d(np.arange(0.0, DURATION + 0.5 * scenario.step, scenario.step), [ONSET])
    np.testing.assert_allclose(check.t, grid, rtol=0, atol=1e-12)
    expected = _closed_form_margin(scenario, grid)
    np.testing.assert_allclose(check.margin, expected, rtol=1e-9)
    shown = [float(m.group(i)) for i in (3, 5)]
    assert shown == pytest.approx(expected.tolist(), rel=5e-4)
    assert [float(m.group(i)) for i in (4, 6)] == pytest.approx(
        (100 * expected / [1500.0, 500.0]).tolist(), rel=5e-4
    )
    assert m.group(1) == check.worst_joint
    assert float(m.group(2)) == pytest.approx(check.worst_at, rel=5e-4)


def test_infeasible_run_reports_its_own_margin(tmp_path: Path) -> None:
    """With saturation at a limit below the torque gravity needs, the run's check is shown."""
    base = experiment_scenario(EXPERIMENTS["paper"], duration=0.3, fault_onset=0.1)
    scenario = dataclasses.replace(base, saturation=[100.0, 500.0])
    result = pinftc.simulate(scenario, "ctc", raise_on_divergence=False)
    check = result.feasibility
    assert check["feasible"] is False and check["worst_joint"] == "joint1"
    # joint 1 needs ≈ (m1 + m2) g r1 cos q_d1 + ... ≥ 100 N m near t = 0 (q_d1 = 0):
    mass, cv, grav = closed_form(np.array([0.0, 1.0]), np.array([2.0, 0.0]), 10.0, 1.0, 9.8)
    required = mass @ np.array([0.0, -9.0]) + cv + grav
    assert check["margin"]["joint1"] <= 100.0 - abs(required[0]) - 2.0 + 1e-9
    from pinftc.report import _feasibility_lines

    fake = reproduce_module.ReproduceSummary(
        out=tmp_path, experiments=["paper"], controllers=["ctc"], gains="paper", metrics={},
        runs={"paper": {"ctc": reproduce_module.RunRecord("paper", "ctc", result)}},
        scenarios={"paper": scenario}, figures=[], viewer_files=[], viewer_note="", files=[],
    )  # fmt: skip
    text = "\n".join(_feasibility_lines(fake, "paper"))
    assert "**infeasible**; worst joint `joint1`" in text
    row = re.search(r"\| `joint1` \| (-?[\d.]+) \| (-?[\d.]+) \|", text)
    assert row is not None
    assert float(row.group(1)) == pytest.approx(check["margin"]["joint1"], rel=5e-4)
    assert float(row.group(2)) == pytest.approx(check["margin_percent"]["joint1"], rel=5e-4)


def test_report_says_when_no_detector_ran(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(reproduce_module, "DETECTOR", None)
    out = reproduce(tmp_path / "o", experiments=["paper"], controllers=["ctc"], duration=0.2,
                    html=False, figures=False)  # fmt: skip
    section = _section((out.out / "report.md").read_text())
    assert "No detector was configured for these runs." in section
    assert "detection delay" not in section


def test_run_table_shows_detection_columns(tmp_path: Path, capsys) -> None:
    toml = (Path(__file__).resolve().parents[1] / "scenarios" / "paper-two-link.toml").read_text()
    toml = toml.replace("onset = 5.0", "onset = 0.5").replace("rate = 1.0", 'rate = "inf"')
    toml += (  # armed after the initial transient (|r| < 5 N m from 0.3 s to the onset)
        '\n[detector]\nkind = "momentum_observer"\ngain = 50.0\nthreshold = 10.0\n'
        "calibration_start = 0.3\n"
    )
    path = tmp_path / "det.toml"
    path.write_text(toml)
    out = tmp_path / "run"
    argv = ["run", str(path), "-c", "aftsmc", "-c", "ctc", "--duration", "1.0"]
    code = cli.main([*argv, "--out", str(out), "--no-html", "-q"])
    assert code in (0, 3)  # 3: a run ended degraded (the fault), not an error
    printed = capsys.readouterr().out.splitlines()
    head = printed[0].split()
    for column in ("detected", "delay", "false", "isolated"):
        assert column in head
    for name in ("aftsmc", "ctc"):
        line = next(x for x in printed if x.startswith(name + " "))
        cells = line.split()
        saved = pinftc.Result.load(out / "runs" / name)
        metrics = saved.metrics().values
        assert float(cells[-4]) == pytest.approx(saved.detected_at, rel=5e-4)
        assert float(cells[-3]) == pytest.approx(metrics["detection_delay"], rel=5e-4)
        assert cells[-2] == ("yes" if metrics["false_alarm"] else "no")
        assert cells[-1] == ",".join(saved.isolated_joints)
        # armed after the transient, the abrupt 30 % loss at 0.5 s is seen after it, no alarm
        assert 0.5 <= saved.detected_at < 1.0 and cells[-2] == "no"


def test_run_table_has_no_detection_columns_without_a_detector(tmp_path: Path, capsys) -> None:
    argv = ["run", "paper-two-link", "--duration", "0.1", "--out", str(tmp_path / "o")]
    assert cli.main([*argv, "--no-html", "-q"]) in (0, 3)  # 3: ended degraded
    assert "detected" not in capsys.readouterr().out
