"""The plant as an axis: a scenario file's ``[plant]``, campaign axes ``plant`` and
``plant.<option>``, ``pinftc run --plant``, ``pinftc tune`` on either plant.

The truth for every MuJoCo row is ``pinftc.simulate(scenario, controller, plant=...)`` on
the scenario rebuilt from what was stored, with the plant built independently (by name,
or as a ``MuJoCoPlant`` with the option), compared bit for bit.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pinftc
from pinftc.campaign import Campaign, ProcessExecutor
from pinftc.cli import main
from pinftc.plants import PLANT_OPTIONS, PlantChoice
from pinftc.plants.mujoco import MuJoCoOptions, MuJoCoPlant
from pinftc.scenario_file import parse_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

REPO = Path(__file__).resolve().parent.parent
TWO_LINK = REPO / "urdf" / "two_link.urdf"
DOC = (REPO / "docs" / "scenario-format.md").read_text()

SAMPLED = f"""\
name = "two-link-sampled"
duration = 0.4
step = 1e-3
integrator = "rk4"
[robot]
urdf = "{TWO_LINK}"
[mode]
kind = "sampled"
period = 2e-3
[[faults]]
kind = "loss_of_effectiveness"
joints = ["joint1"]
onset = 0.1
kappa = 0.4
"""

CAMPAIGN = f"""\
name = "plants"
duration = 0.4
step = 1e-3
integrator = "rk4"
controllers = ["aftsmc"]
[base]
robot = {{ urdf = "{TWO_LINK}" }}
mode = {{ kind = "sampled", period = 2e-3 }}
faults = [{{ kind = "loss_of_effectiveness", joints = ["joint1"], onset = 0.1, kappa = 0.4 }}]
[axes]
plant = ["pinocchio", "mujoco"]
"plant.damping" = [0.0, 0.5]
"""


def _same(a: Any, b: Any) -> bool:
    """Equal, NaN equal to NaN (a stored NaN comes back as NaN)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def _rows_equal(row: dict[str, Any], truth: dict[str, Any]) -> None:
    assert row.keys() == truth.keys()
    for k in truth:
        assert _same(row[k], truth[k]), (k, row[k], truth[k])


# --------------------------------------------------------------------------- [plant]
def test_a_plant_table_gives_the_files_plant_choice() -> None:
    doc = tomllib.loads(SAMPLED)
    assert parse_scenario(doc).plant == PlantChoice()  # absent: pinftc's own
    doc["plant"] = {"kind": "mujoco", "damping": [0.1, 0.2], "joint_limits": True}
    sf = parse_scenario(doc)
    assert sf.plant == PlantChoice("mujoco", {"damping": [0.1, 0.2], "joint_limits": True})
    assert sf.to_dict()["plant"] == {"kind": "mujoco", "damping": [0.1, 0.2], "joint_limits": True}
    plant = sf.plant.make()
    assert isinstance(plant, MuJoCoPlant)
    assert plant.options == MuJoCoOptions(damping=[0.1, 0.2], joint_limits=True)


def test_every_bad_plant_value_is_reported_at_once() -> None:
    doc = tomllib.loads(SAMPLED)
    doc["plant"] = {"kind": "mujoco", "damping": -1.0, "frictionloss": [1.0, 2.0, 3.0]}
    doc["plant"]["joint_limits"] = "yes"
    with pytest.raises(pinftc.errors.ScenarioError) as info:
        parse_scenario(doc)
    assert info.value.problems == [
        'plant.damping must be "model", a number >= 0 or a list of them, got -1.0',
        "plant.frictionloss must have 1 or 2 values (one per joint), got 3",
        "plant.joint_limits must be true or false, got 'yes'",
    ]
    continuous = {"robot": {"name": "two_link"}, "plant": {"kind": "mujoco"}}
    with pytest.raises(pinftc.errors.ScenarioError) as info:
        parse_scenario(continuous)
    assert len(info.value.problems) == 2
    assert "runs sampled mode only" in info.value.problems[0]
    assert 'must be "euler" or "rk4" for the MuJoCo plant' in info.value.problems[1]
    for table, message in (
        ({"damping": 0.5}, 'plant.damping is a MuJoCo option: it needs kind = "mujoco"'),
        ({"kind": "bullet"}, "plant.kind must be one of mujoco, pinocchio, got 'bullet'"),
        ({"kind": "mujoco", "contacts": True}, "plant.contacts is not a known key"),
        ({"kind": "mujoco", "directory": "/tmp"}, "plant.directory is not a known key"),
    ):
        bad = {**tomllib.loads(SAMPLED), "plant": table}
        with pytest.raises(pinftc.errors.ScenarioError, match=re.escape(message)):
            parse_scenario(bad)


def _plant_table() -> dict[str, list[str]]:
    start = DOC.index("### `[plant]`")
    rows: dict[str, list[str]] = {}
    for line in DOC[start:].splitlines()[1:]:
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            rows[re.findall(r"`([a-z_]+)`", cells[0])[0]] = [cells[1], cells[-1]]
        elif rows and not line.startswith("|"):
            break
    return rows


def test_the_documented_plant_keys_and_defaults_are_the_parsers() -> None:
    table = _plant_table()
    assert set(table) == {"kind", *PLANT_OPTIONS}
    assert table["kind"][0] == '`"pinocchio"`'
    assert parse_scenario(tomllib.loads(SAMPLED) | {"plant": {}}).plant.kind == "pinocchio"
    defaults = MuJoCoOptions()
    for key in ("joint_limits", "keep_mujoco_physics"):
        assert table[key][0] == "`false`" and getattr(defaults, key) is False
    for key in ("damping", "frictionloss"):
        assert table[key][0] == "off" and getattr(defaults, key) is None
    assert table["armature"][0] == "the model's" and defaults.armature is None
    for key in PLANT_OPTIONS:
        assert table[key][1].startswith("MuJoCo only"), key


def test_simulate_takes_a_plant_choice() -> None:
    sf = parse_scenario(tomllib.loads(SAMPLED))
    by_choice = pinftc.simulate(sf.scenario, "ctc", plant=PlantChoice("mujoco", {"damping": 0.3}))
    by_plant = pinftc.simulate(sf.scenario, "ctc", plant=MuJoCoPlant(damping=0.3))
    np.testing.assert_array_equal(by_choice.q, by_plant.q)
    own = pinftc.simulate(sf.scenario, "ctc", plant=PlantChoice())
    np.testing.assert_array_equal(own.q, pinftc.simulate(sf.scenario, "ctc").q)
    assert not np.array_equal(own.q, by_choice.q)


def test_mujoco_runs_are_not_batch_compatible(two_link) -> None:
    from pinftc.defaults import default_scenario

    continuous = default_scenario(two_link, duration=0.2)
    assert pinftc.batch_compatible(continuous, "ctc")
    for plant in ("mujoco", PlantChoice("mujoco"), MuJoCoPlant()):
        ok, why = pinftc.batch_compatible(continuous, "ctc", plant=plant)
        assert not ok and "mujoco plant steps with its own integrator" in why
    assert pinftc.batch_compatible(continuous, "ctc", plant=PlantChoice())


# --------------------------------------------------------------------------- campaigns
def test_a_campaigns_mujoco_rows_equal_simulate_on_mujoco(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text(CAMPAIGN)
    campaign = Campaign.from_file(f)
    runs = campaign.runs()
    # pinocchio once (its damping levels are not applied), mujoco at each damping
    assert [(r.levels.get("plant"), r.levels.get("plant.damping")) for r in runs] == [
        ("pinocchio", None),
        ("mujoco", 0.0),
        ("mujoco", 0.5),
    ]
    assert "plant" not in runs[0].scenario  # its key is the one it always had
    assert [r.scenario.get("plant") for r in runs[1:]] == [
        {"kind": "mujoco", "damping": 0.0},
        {"kind": "mujoco", "damping": 0.5},
    ]
    with ProcessExecutor(1) as executor:
        result = campaign.run(tmp_path / "out", executor=executor)
    assert result.complete and set(result.counts()) <= {"recovered", "degraded"}
    plants = {
        runs[0].key: "pinocchio",
        runs[1].key: "mujoco",  # damping 0 is MuJoCo's default: the plant by name
        runs[2].key: MuJoCoPlant(damping=0.5),
    }
    rows = {}
    for key, plant in plants.items():
        spec = result.run_spec(key)
        scenario = result.scenario(key)
        truth = pinftc.simulate(
            scenario, spec.controller, gains=dict(spec.gains), raise_on_divergence=False,
            plant=plant,
        )  # fmt: skip
        row = result.rows[key]
        _rows_equal(row["metrics"], {k: float(v) for k, v in truth.metrics().values.items()})
        outcome = truth.outcome()
        assert row["outcome"] == outcome.kind
        assert _same(row["final_error"], outcome.final_error)
        assert _same(row["t_recover"], outcome.t_recover)
        rows[key] = row["metrics"]
    assert rows[runs[1].key] != rows[runs[2].key] != rows[runs[0].key]  # the plants differ
    # replay rebuilds the run on its plant: the folder's arrays are MuJoCo's
    replayed = tmp_path / "replay"
    argv = ["campaign", "replay", str(tmp_path / "out"), runs[2].key, "--out", str(replayed)]
    assert main([*argv, "--no-html", "-q"]) == 0
    spec = result.run_spec(runs[2].key)
    truth = pinftc.simulate(result.scenario(runs[2].key), spec.controller,
                            gains=dict(spec.gains), plant=MuJoCoPlant(damping=0.5))  # fmt: skip
    np.testing.assert_array_equal(pinftc.Result.load(replayed / "runs" / "aftsmc").q, truth.q)
    table = result.table.set_index("key")
    assert table.loc[runs[0].key, "plant"] == "pinocchio"
    assert math.isnan(table.loc[runs[0].key, "plant.damping"])
    assert table.loc[runs[2].key, "plant.damping"] == 0.5


def test_a_campaign_level_on_mujoco_in_continuous_mode_is_a_problem(tmp_path: Path) -> None:
    text = CAMPAIGN.replace('mode = { kind = "sampled", period = 2e-3 }\n', "")
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(pinftc.errors.ScenarioError) as info:
        Campaign.from_file(f)
    assert any(
        p.startswith('axes.plant = "mujoco": plant.kind = "mujoco" runs sampled mode only')
        for p in info.value.problems
    ), info.value.problems


def test_a_top_level_plant_table_overrides_the_base(tmp_path: Path) -> None:
    text = CAMPAIGN.split("[axes]")[0] + '[plant]\nkind = "mujoco"\nframe = 1\n'
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(pinftc.errors.ScenarioError, match="plant.frame is not a known key"):
        Campaign.from_file(f)
    f.write_text(text.replace("frame = 1", "frictionloss = 0.2"))
    (run,) = Campaign.from_file(f).runs()
    assert run.plant == PlantChoice("mujoco", {"frictionloss": 0.2})


# --------------------------------------------------------------------------- pinftc run
def test_pinftc_run_on_the_mujoco_plant_records_it(tmp_path: Path, capsys) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SAMPLED + '[plant]\nkind = "pinocchio"\n')
    out = tmp_path / "run"
    argv = ["run", str(f), "-c", "ctc", "--plant", "mujoco", "--out", str(out), "-q"]
    assert main([*argv, "--no-html", "--no-fail"]) == 0
    assert json.loads((out / "scenario.json").read_text())["plant"] == {"kind": "mujoco"}
    saved = pinftc.Result.load(out / "runs" / "ctc")
    assert saved.scenario["plant"]["name"] == "mujoco"
    sf = pinftc.load_scenario_file(f)
    truth = pinftc.simulate(sf.scenario, sf.controller("ctc").build(sf.scenario.nominal),
                            plant="mujoco")  # fmt: skip
    np.testing.assert_array_equal(saved.q, truth.q)
    stored = json.loads((out / "metrics.json").read_text())["ctc"]
    for k, v in truth.metrics().values.items():
        assert stored[k] == (None if math.isnan(v) else v), k
    capsys.readouterr()
    continuous = tmp_path / "c.toml"
    continuous.write_text(f'[robot]\nurdf = "{TWO_LINK}"\n')
    assert main(["run", str(continuous), "--plant", "mujoco", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "plant must be pinocchio for a scenario in continuous mode" in err
    assert err.count("\n") == 1 and not (tmp_path / "x").exists()


# --------------------------------------------------------------------------- tuning
def test_tune_runs_its_trials_on_the_files_plant(tmp_path: Path) -> None:
    from pinftc.tuning import outcome_row, tune

    f = tmp_path / "s.toml"
    f.write_text(SAMPLED + '[plant]\nkind = "mujoco"\ndamping = 0.2\n')
    sf = pinftc.load_scenario_file(f)
    start = sf.controller("ctc").gains
    result = tune(sf, "ctc", trials=1, out=tmp_path / "t", figure=False)
    truth = pinftc.simulate(sf.scenario, "ctc", gains=start.to_dict(),
                            raise_on_divergence=False, plant=MuJoCoPlant(damping=0.2))  # fmt: skip
    _rows_equal(result.baseline[0], outcome_row(truth, sf.scenario))
    own = tune(sf, "ctc", trials=1, figure=False, plant="pinocchio")
    truth = pinftc.simulate(sf.scenario, "ctc", gains=start.to_dict(), raise_on_divergence=False)
    _rows_equal(own.baseline[0], outcome_row(truth, sf.scenario))
    # a study on one plant is not resumed as a study on the other
    with pytest.raises(pinftc.errors.OutputError, match="differs in: scenarios"):
        tune(sf, "ctc", trials=1, out=tmp_path / "t", figure=False, plant="pinocchio")
