"""``pinftc robots`` and the catalog behind it: every registered arm, checked by loading it."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest

from pinftc.cli import main
from pinftc.robot import EXAMPLE_ROBOTS, RobotSpec
from pinftc.robots_catalog import format_catalog, robot_catalog

# dof (nv) and nq of the arms issue 4 names, from their URDFs' joint types.
EXPECTED = {
    "panda": (7, 7),
    "ur3": (6, 6),
    "ur5": (6, 6),
    "ur10": (6, 6),
    "kinova": (6, 9),
    "z1": (6, 6),
    "so100": (5, 5),
    "xarm7": (7, 7),
    "two_link": (2, 2),
}


@pytest.fixture(scope="module")
def catalog():
    return {e.name: e for e in robot_catalog()}


def test_every_named_arm_loads_with_its_dimensions(catalog) -> None:
    for name, (nv, nq) in EXPECTED.items():
        entry = catalog[name]
        assert entry.ok, entry.error
        assert (entry.nv, entry.nq) == (nv, nq), name
        assert len(entry.joint_names) == nv == len(entry.effort_limit)


def test_effort_limits_are_the_urdf_values(catalog) -> None:
    """Read independently from the URDF XML."""
    for name in ("panda", "ur5", "kinova", "xarm7"):
        entry = catalog[name]
        tree = ET.parse(entry.urdf)
        urdf = [
            float(tree.find(f".//joint[@name='{j}']/limit").get("effort"))
            for j in entry.joint_names
        ]
        assert list(entry.effort_limit) == pytest.approx(urdf)


def test_grippers_are_locked(catalog) -> None:
    assert catalog["panda"].locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    assert all("finger" not in j for j in catalog["panda"].joint_names)


def test_broken_entries_are_reported_not_raised(monkeypatch) -> None:
    monkeypatch.setitem(EXAMPLE_ROBOTS, "ghost", RobotSpec("ghost_description/urdf/ghost.urdf"))
    monkeypatch.setitem(EXAMPLE_ROBOTS, "baxter", RobotSpec("baxter_description/urdf/baxter.urdf"))
    entries = {e.name: e for e in robot_catalog(["ghost", "baxter", "panda"])}
    assert not entries["ghost"].ok and "does not exist" in entries["ghost"].error
    assert not entries["baxter"].ok and "branched" in entries["baxter"].error
    assert entries["panda"].ok
    text = format_catalog(list(entries.values()))
    assert "not loadable from the installed data:" in text
    assert "ghost:" in text and "baxter:" in text
    assert text.splitlines()[2].startswith("panda ")


def test_command_table_and_json(capsys) -> None:
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    header, rule, *rows = out.splitlines()
    assert header.split()[:4] == ["name", "dof", "nq", "nv"]
    kinova = next(r for r in rows if r.startswith("kinova "))
    assert kinova.split()[:4] == ["kinova", "6", "9", "6"] and "40 80 40 20 20 20" in kinova
    assert main(["robots", "--json", "panda", "ur5"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == ["panda", "ur5"]
    assert data[0]["dof"] == 7 and data[0]["effort_limit"] == [87.0] * 4 + [12.0] * 3


def test_command_joints_option(capsys) -> None:
    assert main(["robots", "--joints", "z1"]) == 0
    assert "joints: joint1, joint2" in capsys.readouterr().out


def test_command_bad_and_broken_names(monkeypatch, capsys) -> None:
    assert main(["robots", "pandaa"]) == 2
    assert "unknown robot 'pandaa'; valid choices: " in capsys.readouterr().err
    monkeypatch.setitem(EXAMPLE_ROBOTS, "ghost", RobotSpec("ghost_description/urdf/ghost.urdf"))
    assert main(["robots", "ghost"]) == 1
    captured = capsys.readouterr()
    assert "ghost:" in captured.out and "do not load" in captured.err


def test_help_shows_examples(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["robots", "--help"])
    assert "examples:" in capsys.readouterr().out
