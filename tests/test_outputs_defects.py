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


# --------------------------------------------------------------------------- point 16
def test_runs_sharing_a_controller_get_distinct_legend_labels() -> None:
    from types import SimpleNamespace

    from pinftc.plotting import run_labels

    same = {"label": "AFTSMC (proposed)"}
    runs = {
        k: SimpleNamespace(controller=same) for k in ("pinocchio", "mujoco", "mujoco + damping")
    }
    labels = run_labels(runs)  # type: ignore[arg-type]
    assert labels == {
        "pinocchio": "AFTSMC (proposed), pinocchio",
        "mujoco": "AFTSMC (proposed), mujoco",
        "mujoco + damping": "AFTSMC (proposed), mujoco + damping",
    }
    # distinct controllers keep their own labels
    other = {"aftsmc": SimpleNamespace(controller=same),
             "ctc": SimpleNamespace(controller={"label": "computed torque"})}  # fmt: skip
    assert run_labels(other) == {"aftsmc": "AFTSMC (proposed)", "ctc": "computed torque"}  # type: ignore[arg-type]


def test_campaign_heatmap_of_one_long_joint_list_lays_out(tmp_path: Path) -> None:
    import warnings
    from types import SimpleNamespace

    from pinftc.campaign.report import _Entry, _heatmap

    level = ["panda_joint1", "panda_joint2", "panda_joint3"]
    run = SimpleNamespace(controller="aftsmc", key="k", levels={"fault.joints": level})
    entry = _Entry(run, "loss_of_effectiveness", None, "all", "recovered", 1e-3, True, "")  # type: ignore[arg-type]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # "constrained_layout not applied" was a UserWarning
        path, _ = _heatmap([entry], ["fault.joints"], "aftsmc", 0.01, tmp_path / "h.png")
    assert path is not None and path.read_bytes()[:4] == b"\x89PNG"


def test_docs_build_keeps_pinftc_info_records_out(monkeypatch: pytest.MonkeyPatch) -> None:
    import logging
    import runpy
    import sys
    from types import SimpleNamespace

    conf = Path(__file__).resolve().parents[1] / "docs" / "conf.py"
    fake = SimpleNamespace(generate=lambda: None, GALLERY_SRC=Path("gallery"))
    monkeypatch.setitem(sys.modules, "pinftc_docs", fake)
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.setenv("MPLBACKEND", "Agg")  # conf.py sets a default
    logger, root = logging.getLogger("pinftc"), logging.getLogger()
    before = logger.level, root.level
    try:
        # whatever the build's logging setup lets through (here: everything from INFO up)
        root.setLevel(logging.INFO)
        assert logging.getLogger("pinftc.plants.mujoco").isEnabledFor(logging.INFO)
        runpy.run_path(str(conf))
        assert not logging.getLogger("pinftc.plants.mujoco").isEnabledFor(logging.INFO)
        assert logging.getLogger("pinftc.plants.mujoco").isEnabledFor(logging.WARNING)
    finally:
        logger.setLevel(before[0])
        root.setLevel(before[1])


# --------------------------------------------------------------------------- point 15
def _fake_trial(number: int, t_conv: float) -> object:
    from types import SimpleNamespace

    row = {"convergence_time_e1": t_conv, "chattering_index": 10.0 + number,
           "peak_u1": 1.0 + number, "peak_u2": 2.0, "step": 1e-3}  # fmt: skip
    return SimpleNamespace(
        number=number,
        user_attrs={"metrics": [row]},
        constraints={"recovered": -1.0, "converged": 0.0},
    )


def test_pareto_plot_shows_trials_that_converge_at_once_at_the_step() -> None:
    import matplotlib

    matplotlib.use("Agg")
    from types import SimpleNamespace

    import matplotlib.pyplot as plt

    from pinftc import tuning

    # 13 of 15 trials inside the band from the first sample: t_conv = 0 (the case)
    done = [_fake_trial(i, 0.0 if i < 13 else 0.5 + i) for i in range(15)]
    budget = SimpleNamespace(effort=[[20.0, 20.0]], chattering=[100.0], band=[0.01])
    result = SimpleNamespace(budget=budget, trial=3, controller="aftsmc", trials=15, seed=0,
                             feasible=True)  # fmt: skip
    pts = tuning.pareto_points(done, budget)
    assert pts[:13, 0].tolist() == [1e-3] * 13  # floored at the step h, as the score is
    assert pts[13:, 0].tolist() == [13.5, 14.5]
    fig = tuning._draw_pareto(plt, done, result)  # type: ignore[arg-type]
    try:
        for ax in fig.axes:
            xy = np.concatenate([c.get_offsets() for c in ax.collections if len(c.get_offsets())])
            assert np.all(xy > 0)  # nothing a log axis drops
            shown = {tuple(p) for p in np.asarray(xy).tolist()}
            # every trial is drawn (the best one twice: its own point and the star)
            assert len(shown) == len({tuple(p) for p in pts[:, list(_panel(ax))].tolist()})
    finally:
        plt.close(fig)


def _panel(ax: object) -> tuple[int, int]:
    names = ("convergence time", "chattering", "peak")
    x = next(i for i, n in enumerate(names) if ax.get_xlabel().startswith(n))  # type: ignore[attr-defined]
    y = next(i for i, n in enumerate(names) if ax.get_ylabel().startswith(n))  # type: ignore[attr-defined]
    return x, y


def test_best_toml_says_the_convergence_time_is_floored_at_the_step(tmp_path: Path) -> None:
    from pinftc import tuning

    path = tmp_path / "short.toml"
    path.write_text('duration = 0.3\n[robot]\nname = "two_link"\n[[faults]]\nonset = 0.15\n'
                    'kind = "loss_of_effectiveness"\n')  # fmt: skip
    tuning.tune(path, "ctc", trials=2, seed=1, out=tmp_path / "o", figure=False)
    text = (tmp_path / "o" / "best.toml").read_text()
    assert "t_conv_e1 floored at the step h)" in text


# --------------------------------------------------------------------------- point 10
def test_run_says_what_a_file_leaves_out_and_what_the_default_scenario_adds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pinftc.cli import main

    only = tmp_path / "only.toml"
    only.write_text('duration = 0.1\n[robot]\nname = "two_link"\n')
    assert main(["run", str(only), "--out", str(tmp_path / "a"), "--no-html"]) == 0
    err = capsys.readouterr().err
    assert (
        "pinftc run: note: only.toml: no [[faults]]: the run is fault-free; saturation = none: "
        "torques are not clipped (a scenario file has only the faults and limits it writes"
    ) in err
    sf = pinftc.load_scenario_file(only)  # the rule itself: nothing that was not written
    assert sf.scenario.faults == () and sf.scenario.saturation is None
    argv = ["run", "--robot", "two_link", "--duration", "0.1", "--out", str(tmp_path / "b")]
    assert main([*argv, "--no-html"]) == 0
    err = capsys.readouterr().err
    assert "pinftc run: note: default scenario for two_link: 1 fault(s) (onset 0.05 s)" in err
    assert "and URDF torque limits" in err and "a scenario file has only what it writes" in err
    # a file that writes its fault and limits gets no note; --quiet prints none
    full = tmp_path / "full.toml"
    full.write_text(
        'duration = 0.1\nsaturation = "urdf"\n[robot]\nname = "two_link"\n'
        '[[faults]]\nkind = "bias"\nbias = 1.0\nonset = 0.05\n'
    )
    assert main(["run", str(full), "--out", str(tmp_path / "c"), "--no-html"]) == 0
    assert "note:" not in capsys.readouterr().err
    assert main(["run", str(only), "--out", str(tmp_path / "d"), "--no-html", "-q"]) == 0
    assert "note:" not in capsys.readouterr().err
