"""Campaign runs grouped into lockstep batches (``group_size``): every stored row is the one
the single-run path stores, whatever the grouping, with faults of several kinds, diverging
members, incompatible runs and runs that raise inside a group.

The single-run path (``group_size = 1``) is the reference here; it is itself checked against
fresh ``simulate`` calls in tests/test_campaign.py, and ``simulate_batch`` against
``simulate`` and the generic path in tests/test_simulate_batch.py.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

import pinftc.batch
from pinftc.campaign import Campaign, SerialExecutor
from pinftc.campaign.coordinator import DEFAULT_GROUP_SIZE, group_tasks
from pinftc.campaign.runs import RunRecord, execute
from pinftc.cli import main
from pinftc.errors import ParameterError, ScenarioError

REPO = Path(__file__).resolve().parent.parent
TWO_LINK = REPO / "urdf" / "two_link.urdf"

LOE = {"kind": "loss_of_effectiveness", "joints": ["joint1"], "onset": 0.1, "kappa": 0.6}
BIAS = {"kind": "bias", "joints": "all", "onset": 0.15, "bias": [2.0, -1.0], "rate": 20.0}
NOISE = {"kind": "sensor_noise", "joints": "all", "onset": 0.1, "std": 1e-6, "seed": 1}


def _doc(urdf: Path = TWO_LINK, **extra: Any) -> dict[str, Any]:
    return {
        "name": "grouped",
        "duration": 0.4,
        "step": 1e-3,
        "controllers": ["aftsmc", "ctc", "smc"],
        "base": {
            "robot": {"urdf": str(urdf)},
            "initial": {"q": [0.05, 0.0]},
            "reference": {"kind": "sinusoid", "amplitude": [0.1, 0.1], "frequency": [2.0, 3.0]},
            "faults": [LOE, BIAS, NOISE],
        },
        "axes": {
            # a second sensor-noise fault has no compiled form
            "fault.kind": ["loss_of_effectiveness", "sensor_noise"],
            "fault.onset": [0.1, 0.2],
            "velocity_bound": [1e4, 0.2],  # 0.2 rad/s < the reference speed: diverge
            "nominal.scale": [1.0, 0.95],  # two nominal models: two groups per law
        },
        "criteria": {"band": 0.05, "hold": 0.1},
        **extra,
    }


class _CountBatches:
    """Wraps the lockstep engine as simulate_batch calls it: records each batch size."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, fail: bool = False) -> None:
        self.sizes: list[int] = []
        self.fail = fail
        self.real = pinftc.batch.run_lockstep
        monkeypatch.setattr(pinftc.batch, "run_lockstep", self)

    def __call__(self, runs: list[Any], *args: Any, **kwargs: Any) -> Any:
        self.sizes.append(len(runs))
        if self.fail:
            raise RuntimeError("the batch failed as a whole")
        return self.real(runs, *args, **kwargs)


def _stored(result: Any) -> dict[str, dict[str, Any]]:
    """Stored rows by key, wall time dropped (NaN-safe comparison through repr)."""
    return {
        k: repr({f: v for f, v in row.items() if f != "wall_s"}) for k, row in result.rows.items()
    }


def _same_record(a: RunRecord, b: RunRecord) -> bool:
    return repr({**vars(a), "wall_s": 0}) == repr({**vars(b), "wall_s": 0})


def test_grouped_campaign_stores_the_rows_of_the_single_run_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    campaign = Campaign.from_dict(_doc())
    runs = campaign.runs()
    assert len(runs) == 4 * 2 * 2 * 3
    batches = _CountBatches(monkeypatch)
    alone = campaign.run(tmp_path / "g1", executor=SerialExecutor(), group_size=1)
    assert batches.sizes == []  # group_size 1: every run through simulate alone
    grouped = campaign.run(tmp_path / "g8", executor=SerialExecutor(), group_size=8)
    # compatible: {aftsmc, ctc, smc} x 2 nominals = 6 groups of (loss, bias) x 2 onsets x 2
    # bounds
    assert sorted(batches.sizes) == [4] * 6
    outcomes = set(alone.table.outcome)
    assert {"diverged", "recovered"} <= outcomes, outcomes
    columns = [c for c in alone.table.columns if c != "wall_s"]
    assert alone.table[columns].equals(grouped.table[columns])
    assert _stored(alone) == _stored(grouped)
    # the coordinator's tasks: batch_groups' groups cut at group_size, the rest alone
    tasks = group_tasks(runs, 3)
    assert sorted(len(t) for t in tasks if len(t) > 1) == [3] * 6
    assert sum(len(t) == 1 for t in tasks) == 48 - 18
    assert sorted(r.key for t in tasks for r in t) == sorted(r.key for r in runs)
    for task in tasks:
        if len(task) > 1:
            assert len({(r.controller, r.levels["nominal.scale"]) for r in task}) == 1
            assert all(r.scenario["faults"][0]["kind"] != "sensor_noise" for r in task)


def test_a_group_with_incompatible_and_failing_members(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    doomed = tmp_path / "doomed.urdf"
    shutil.copy(TWO_LINK, doomed)
    good = Campaign.from_dict(_doc()).runs()
    bad = Campaign.from_dict(_doc(doomed)).runs()
    doomed.write_text("<robot name='broken'><link name=")  # its runs raise when built
    by = {(r.controller, r.levels["fault.kind"], r.levels["velocity_bound"]): r for r in good}
    noise, loe = "sensor_noise", "loss_of_effectiveness"
    task = [
        by["aftsmc", loe, 1e4],
        by["smc", loe, 1e4],  # another law: a lockstep group of its own
        by["aftsmc", noise, 1e4],  # incompatible faults
        bad[0],  # raises inside the group
        by["aftsmc", loe, 0.2],  # diverges
        by["ctc", loe, 1e4],  # another law: another lockstep group
    ]
    singles = [execute(spec)[0] for spec in task]
    assert [r.outcome for r in singles][3:5] == ["error", "diverged"]
    assert "cannot parse URDF" in singles[3].message
    batches = _CountBatches(monkeypatch)
    records = execute(task)
    assert sorted(batches.sizes) == [1, 1, 2]  # (aftsmc x 2), (smc), (ctc); the rest alone
    assert [r.key for r in records] == [s.key for s in task]
    assert all(_same_record(a, b) for a, b in zip(records, singles, strict=True))
    # the batch raising as a whole: each member is rerun alone, none is lost
    failing = _CountBatches(monkeypatch, fail=True)
    records = execute(task)
    assert failing.sizes and all(_same_record(a, b) for a, b in zip(records, singles, strict=True))
    # and inside a campaign (the coordinator cannot build them either: tasks alone)
    shutil.copy(TWO_LINK, doomed)
    doc = _doc()
    doc["axes"] = {"robot": [str(TWO_LINK), str(doomed)], "velocity_bound": [1e4, 0.2]}
    campaign = Campaign.from_dict(doc)
    doomed.write_text("<robot name='broken'><link name=")
    alone = campaign.run(tmp_path / "c1", executor=SerialExecutor(), group_size=1)
    grouped = campaign.run(tmp_path / "c8", executor=SerialExecutor(), group_size=8)
    assert _stored(alone) == _stored(grouped)
    assert set(alone.table.outcome) >= {"error", "diverged"} and len(alone.table) == 12


def test_group_size_from_the_file_the_api_and_the_command_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    assert Campaign.from_dict(_doc()).spec.group_size is None
    spec = Campaign.from_dict(_doc(execution={"group_size": 3})).spec
    assert spec.group_size == 3
    for bad, expected in (
        ({"group_size": 0}, "execution.group_size must be an integer >= 1, got 0"),
        ({"group_size": True}, "execution.group_size must be an integer >= 1, got True"),
        ({"threads": 2}, "execution.threads is not a known key"),
        (4, "execution must be a table, got 4"),
    ):
        with pytest.raises(ScenarioError) as info:
            Campaign.from_dict(_doc(execution=bad))
        assert any(expected in p for p in info.value.problems), info.value.problems
    campaign = Campaign.from_dict(_doc(execution={"group_size": 3}))
    with pytest.raises(ParameterError, match="group_size"):
        campaign.run(tmp_path / "x", executor=SerialExecutor(), group_size=0)
    batches = _CountBatches(monkeypatch)
    campaign.run(tmp_path / "file", executor=SerialExecutor())  # the file's 3
    assert batches.sizes and max(batches.sizes) == 3
    batches.sizes.clear()
    campaign.run(tmp_path / "api", executor=SerialExecutor(), group_size=2)  # the call's 2
    assert batches.sizes and max(batches.sizes) == 2
    assert 1 < DEFAULT_GROUP_SIZE <= pinftc.batch.DEFAULT_GROUP_SIZE
    f = tmp_path / "c.toml"
    f.write_text('name = "c"\nbase = "paper-two-link"\n')
    assert main(["campaign", str(f), "--out", str(tmp_path / "cli"), "--group-size", "0"]) == 2
    assert "--group-size" in capsys.readouterr().err
