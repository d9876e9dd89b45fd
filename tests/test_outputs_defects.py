"""Issue 23, points 10, 13-18: scenario consistency and outputs that read right."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.errors import ScenarioError, URDFParseError
from pinftc.robot import RobotModel


# --------------------------------------------------------------------------- point 17
def test_a_sampled_period_not_shorter_than_the_duration_is_refused(two_link: RobotModel) -> None:
    base = pinftc.default_scenario(two_link, duration=0.01)
    for period in (0.02, 0.01):  # longer than, and equal to, the duration: one update only
        with pytest.raises(ScenarioError, match=r"mode.period must be < duration \(0.01 s\)"):
            dataclasses.replace(base, mode=pinftc.SampledMode(period=period))
    # shorter is a real digital controller (two updates)
    ok = dataclasses.replace(base, mode=pinftc.SampledMode(period=0.005))
    assert isinstance(ok.mode, pinftc.SampledMode) and ok.mode.period == 0.005


def test_a_scenario_file_with_a_period_over_its_duration_lists_the_problem(tmp_path: Path) -> None:
    path = tmp_path / "slow.toml"
    path.write_text(
        'duration = 0.5\n[robot]\nname = "two_link"\n[mode]\nkind = "sampled"\nperiod = 1.0\n'
    )
    with pytest.raises(ScenarioError) as info:
        pinftc.load_scenario_file(path)
    assert any("mode.period must be < duration (0.5 s)" in p for p in info.value.problems)


# --------------------------------------------------------------------------- point 18
def test_load_robot_takes_package_dirs_none_like_locked_joints_none() -> None:
    arm = pinftc.load_robot("two_link", package_dirs=None, locked_joints=None)
    assert arm.nv == 2


def test_a_broken_mjcf_file_is_named_as_mjcf(tmp_path: Path) -> None:
    bad = tmp_path / "arm.xml"
    bad.write_text("<mujoco><worldbody>")  # not well-formed
    with pytest.raises(URDFParseError, match=r"^cannot parse MJCF '.*arm\.xml'"):
        pinftc.load_robot(bad)
    assert str(URDFParseError("a/b.urdf", "x")).startswith("cannot parse URDF 'a/b.urdf'")


def test_run_help_says_mjcf_works(capsys: pytest.CaptureFixture[str]) -> None:
    from pinftc.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "robot name, or path to a URDF or MJCF (.xml) file" in text


def test_an_mjcf_file_name_given_to_robot_is_a_path_not_a_robot_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shipped = pinftc.load_robot("three_link_mjcf").urdf_path
    (tmp_path / "mine.xml").write_bytes(Path(shipped).read_bytes())
    (tmp_path / "s.toml").write_text('duration = 0.01\n[robot]\nname = "two_link"\n')
    monkeypatch.chdir(tmp_path)
    # no slash in the name: before, only ".urdf" made it a path ("unknown robot 'mine.xml'")
    sf = pinftc.load_scenario_file(tmp_path / "s.toml", robot="mine.xml")
    assert Path(sf.scenario.robot.urdf_path) == (tmp_path / "mine.xml").resolve()
    assert sf.scenario.robot.nv == 3 and sf.scenario.name.endswith("-mine")


# --------------------------------------------------------------------------- point 14
def test_run_table_labels_the_commanded_peak_and_adds_the_applied_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pinftc.cli import main

    path = tmp_path / "clipped.toml"
    # The paper's arm from rest off the reference: the command exceeds a 5 N m limit.
    path.write_text(
        'duration = 0.2\nsaturation = [5.0, 5.0]\n[robot]\nname = "two_link"\n'
        "[initial]\nq = [0.5, 0.5]\nv = 0.0\n"
    )
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-html", "-q", "--no-fail"]) == 0
    lines = capsys.readouterr().out.splitlines()
    head = lines[0]
    assert "peak |tau| cmd [N m]" in head and "peak |tau| applied [N m]" in head
    cells = lines[2].split()
    commanded, applied = float(cells[-2]), float(cells[-1])
    result = pinftc.Result.load(out / "runs" / "aftsmc")
    assert commanded == pytest.approx(float(np.max(np.abs(result.tau))), rel=1e-3)
    assert commanded > 5.0
    # no fault: the applied torque is the command clipped at the limit, which it reached
    assert applied == 5.0


# --------------------------------------------------------------------------- point 13
def test_metric_json_keeps_never_and_undefined_apart() -> None:
    from pinftc.metrics import metric_from_json, metric_to_json, metrics_from_json

    assert metric_to_json(math.inf) == "inf" and metric_to_json(-math.inf) == "-inf"
    assert metric_to_json(math.nan) is None and metric_to_json(0.25) == 0.25
    text = json.dumps({"a": {"d": metric_to_json(math.inf), "c": metric_to_json(math.nan)}})
    back = metrics_from_json(json.loads(text))
    assert back["a"]["d"] == math.inf and math.isnan(back["a"]["c"])
    with pytest.raises(pinftc.errors.ParameterError, match="'never'"):
        metric_from_json("never")


def test_run_metrics_json_writes_a_never_detected_fault_as_inf(tmp_path: Path) -> None:
    from pinftc.cli import main
    from pinftc.metrics import metrics_from_json

    path = tmp_path / "undetected.toml"
    # A threshold no residual reaches: the fault at 0.05 s is never detected (delay inf);
    # 0.1 s from rest off the reference never converges (convergence time NaN).
    path.write_text(
        'duration = 0.1\n[robot]\nname = "two_link"\n[initial]\nq = [0.5, 0.5]\nv = 0.0\n'
        '[[faults]]\nkind = "loss_of_effectiveness"\nonset = 0.05\nrate = "inf"\n'
        "[detector]\nthreshold = 1e9\n"
    )
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-html", "-q", "--no-fail"]) == 0
    written = json.loads((out / "metrics.json").read_text())["aftsmc"]
    assert written["detection_delay"] == "inf"
    assert written["convergence_time_e1"] is None
    values = pinftc.Result.load(out / "runs" / "aftsmc").metrics().values
    back = metrics_from_json(written)
    assert back.keys() == values.keys()
    for key, value in values.items():  # the floats that were written, NaN and inf included
        assert (math.isnan(back[key]) and math.isnan(value)) or back[key] == value, key
    saved = json.loads((out / "runs" / "aftsmc.json").read_text())["metrics"]["values"]
    assert saved["detection_delay"] == "inf"


def test_report_metric_cells_say_never_for_inf_and_na_for_nan() -> None:
    from pinftc.report import _metric

    assert _metric(math.inf) == "never" and _metric(math.nan) == "n/a"
    assert _metric(0.5) == "0.5"
