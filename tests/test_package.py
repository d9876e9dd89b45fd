"""Packaging (issue 2, part 1): light import, sorted exports, shipped data in the wheel."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import pinftc

REPO = Path(__file__).resolve().parents[1]


def test_import_does_not_pull_in_optional_heavy_modules():
    code = (
        "import sys, json, pinftc; "
        "print(json.dumps(sorted(m for m in sys.modules "
        "if m.split('.')[0] in ('matplotlib', 'meshcat', 'yourdfpy', 'trimesh'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    ).stdout
    assert json.loads(out) == []


def _isort_key(name: str) -> tuple[int, str]:
    """ruff RUF022 order: SCREAMING_CASE constants, then CamelCase classes, then the rest."""
    if name.isupper() or (name.upper() == name and not name.startswith("_")):
        return (0, name)
    if name[0].isupper():
        return (1, name)
    return (2, name)


@pytest.mark.parametrize(
    "module",
    [
        "pinftc",
        "pinftc.errors",
        "pinftc.faults",
        "pinftc.references",
        "pinftc.disturbances",
        "pinftc.detection",
        "pinftc.analysis",
        "pinftc.disturbance",
        "pinftc.reference",
        "pinftc.robot",
        "pinftc.scenario",
        "pinftc.simulator",
        "pinftc.result",
        "pinftc.metrics",
        "pinftc.integrators",
        "pinftc.controllers",
        "pinftc.controllers.registry",
        "pinftc.plants",
        "pinftc.plants.base",
        "pinftc.outcome",
        "pinftc.scenario_dict",
        "pinftc.sampled_mode",
        "pinftc.campaign",
        "pinftc.campaign.spec",
        "pinftc.campaign.caches",
        "pinftc.campaign.runs",
        "pinftc.campaign.executors",
        "pinftc.campaign.store",
        "pinftc.campaign.table",
        "pinftc.campaign.report",
        "pinftc.campaign.coordinator",
    ],
)
def test_all_is_sorted_and_complete(module):
    mod = importlib.import_module(module)
    names = list(mod.__all__)
    assert names == sorted(names, key=_isort_key), module
    assert len(set(names)) == len(names)
    for name in names:
        assert hasattr(mod, name), f"{module}.{name}"


def test_version():
    from importlib.metadata import version

    assert pinftc.__version__ == version("pinftc")


def test_public_errors_derive_from_pinftc_error():
    from pinftc import errors

    exported = [getattr(errors, n) for n in errors.__all__]
    classes = [obj for obj in exported if isinstance(obj, type) and issubclass(obj, BaseException)]
    module_classes = [
        obj
        for obj in vars(errors).values()
        if isinstance(obj, type)
        and issubclass(obj, BaseException)
        and obj.__module__ == errors.__name__
    ]
    assert set(module_classes) <= set(classes)  # every error class is exported
    for cls in classes:
        if issubclass(cls, Warning):
            assert cls is pinftc.PinftcWarning
            assert issubclass(cls, UserWarning)
        else:
            assert issubclass(cls, pinftc.PinftcError), cls


def test_the_public_face_is_small():
    """At most 40 top-level names (issue 20): the verbs and a first script's types."""
    assert len(pinftc.__all__) <= 40
    for name in ("simulate", "simulate_batch", "load_robot", "Scenario", "Result", "Campaign"):
        assert name in pinftc.__all__


def test_heavy_stacks_load_lazily():
    """``import pinftc`` loads no campaign, tuning, table, plot, cluster or MuJoCo stack."""
    heavy = ("optuna", "distributed", "dask", "pandas", "pyarrow", "matplotlib", "mujoco")
    code = (
        "import sys, json, pinftc; "
        f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({heavy!r})))); "
        "print(json.dumps(sorted(m for m in sys.modules "
        "if m.startswith(('pinftc.campaign', 'pinftc.tuning', 'scipy.')) "
        "and not m.startswith(('scipy._', 'scipy.version')))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    ).stdout.splitlines()
    assert json.loads(out[0]) == []
    # numba imports the top-level scipy package to check its version (scipy/__init__ and
    # its private helpers); no scipy subpackage more
    assert json.loads(out[1]) == []
    lazy = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys, pinftc; pinftc.Campaign; pinftc.tune; "
            "print('pinftc.campaign' in sys.modules, 'pinftc.tuning' in sys.modules)",
        ],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    ).stdout.split()
    assert lazy == ["True", "True"]


def test_names_off_the_top_level_warn_with_their_home():
    """Every name that left the top level still resolves, to its home's object, with a
    DeprecationWarning naming that home."""
    import importlib

    assert len(pinftc._MOVED) >= 60
    for name, home in pinftc._MOVED.items():
        assert name not in pinftc.__all__
        with pytest.warns(DeprecationWarning, match=rf"use {home}\.{name}\b"):
            value = getattr(pinftc, name)
        assert value is getattr(importlib.import_module(home), name)
    with pytest.raises(AttributeError, match="NoSuchName"):
        pinftc.NoSuchName  # noqa: B018


def test_namespaces_are_attributes():
    for name in (
        "faults",
        "errors",
        "controllers",
        "references",
        "disturbances",
        "detection",
        "analysis",
        "plants",
        "integrators",
    ):
        module = getattr(pinftc, name)
        assert module.__name__ == f"pinftc.{name}"
        assert module.__all__
        for attr in module.__all__:
            assert hasattr(module, attr), f"pinftc.{name}.{attr}"


def test_wheel_ships_the_urdf_and_py_typed(installed_wheel):
    with zipfile.ZipFile(installed_wheel.wheel) as zf:
        names = set(zf.namelist())
        assert "pinftc/_urdf/two_link.urdf" in names
        assert "pinftc/py.typed" in names
        assert "pinftc/__init__.py" in names
        shipped = zf.read("pinftc/_urdf/two_link.urdf")
    assert shipped == (REPO / "urdf" / "two_link.urdf").read_bytes()


def test_installed_wheel_finds_the_shipped_urdf_by_name(installed_wheel, tmp_path):
    """A plain (non-editable) install: pinftc and its URDF come from the install, not the repo."""
    site = installed_wheel.site
    code = (
        "import json, pinftc; r = pinftc.load_robot('two_link'); "
        "print(json.dumps([pinftc.__file__, str(r.urdf_path), r.nv, r.gravity]))"
    )
    module_file, urdf, nv, gravity = installed_wheel.run(code, cwd=tmp_path)
    assert Path(module_file).is_relative_to(site)
    assert Path(urdf).is_relative_to(site)
    assert Path(urdf).name == "two_link.urdf"
    assert (nv, gravity) == (2, 9.8)


def test_installed_wheel_ships_the_campaigns(installed_wheel, tmp_path):
    """Shipped campaign names resolve to the installed package data, not the repository."""
    with zipfile.ZipFile(installed_wheel.wheel) as zf:
        names = set(zf.namelist())
    for name in ("paper-faults", "panda-single-joint"):
        assert f"pinftc/_campaigns/{name}.toml" in names
    code = (
        "import json; from pinftc.campaign.spec import resolve_campaign_path; "
        "print(json.dumps(str(resolve_campaign_path('paper-faults'))))"
    )
    path = installed_wheel.run(code, cwd=tmp_path)
    assert Path(path).is_relative_to(installed_wheel.site)
