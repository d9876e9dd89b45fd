"""Controllers from other packages: the entry-point group ``pinftc.controllers``.

The plugins are real installed distributions: wheels built here (a zip with its
``.dist-info``, as any build backend writes it) and installed with pip into a venv that
sees this checkout's pinftc. The example package of examples/plugin_package is one of them.
A plugin's module is imported only when its name is asked for; a spy module proves it by
writing a marker file when imported.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.controllers import registry
from pinftc.errors import PinftcWarning, PluginError, ScenarioError, UnknownControllerError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "plugin_package"

SPY = """\
import os
from pathlib import Path

Path(os.environ["PINFTC_SPY_MARKER"]).write_text("imported")

from my_pd import PDGravity


class Spy(PDGravity):
    name = "spy"
    label = "spy"
"""

BROKEN = 'raise ImportError("needs the frobnicator library")\n'

NOT_A_CONTROLLER = "def thing():\n    return 1\n"

TEST_POINTS = {
    "spy": "pinftc_spy:Spy",
    "ctc": "pinftc_spy:Spy",  # shadows a built-in name: the built-in wins
    "my_broken": "pinftc_broken:Broken",
    "not_a_controller": "pinftc_notctl:thing",
}


def build_wheel(folder: Path, dist: str, modules: dict[str, str], points: dict[str, str]) -> Path:
    """A pure-Python wheel holding ``modules`` and declaring ``points`` in the group."""
    stem = f"{dist.replace('-', '_')}-0.1.0"
    info = f"{stem}.dist-info"
    files = {f"{name}.py": text for name, text in modules.items()}
    files[f"{info}/METADATA"] = f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1.0\n"
    files[f"{info}/WHEEL"] = (
        "Wheel-Version: 1.0\nGenerator: tests\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    )
    lines = [f"{name} = {value}" for name, value in points.items()]
    files[f"{info}/entry_points.txt"] = "[pinftc.controllers]\n" + "\n".join(lines) + "\n"
    record = []
    for path, text in files.items():
        data = text.encode()
        digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        record.append(f"{path},sha256={digest},{len(data)}")
    files[f"{info}/RECORD"] = "\n".join([*record, f"{info}/RECORD,,"]) + "\n"
    wheel = folder / f"{stem}-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as zf:
        for path, text in files.items():
            zf.writestr(path, text)
    return wheel


def example_points() -> dict[str, str]:
    """The entry points examples/plugin_package/pyproject.toml declares."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    return dict(project["entry-points"]["pinftc.controllers"])


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A venv on this interpreter's packages with the example and the test plugins installed."""
    root = tmp_path_factory.mktemp("plugins")
    env = root / "venv"
    subprocess.run(
        [sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(env)],
        check=True,
        timeout=120,
    )
    example = build_wheel(
        root,
        "pinftc-my-pd",
        {"my_pd": (EXAMPLE / "my_pd.py").read_text()},
        example_points(),
    )
    tests = build_wheel(
        root,
        "pinftc-test-plugins",
        {"pinftc_spy": SPY, "pinftc_broken": BROKEN, "pinftc_notctl": NOT_A_CONTROLLER},
        TEST_POINTS,
    )
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(env / "bin" / "python"), "install", "-q"]
        + ["--no-deps", "--no-index", "--no-build-isolation", str(example), str(tests)],
        check=True,
        timeout=300,
        capture_output=True,
    )
    return env


def run_in(venv: Path, args: list[str], cwd: Path, **env: str) -> subprocess.CompletedProcess:
    environ = dict(os.environ)
    environ["PYTHONPATH"] = str(ROOT)  # this checkout's pinftc, not the editable install's
    environ.update(env)
    return subprocess.run(
        [str(venv / "bin" / "python"), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=environ,
        timeout=600,
        check=False,
    )


def cli(venv: Path, args: list[str], cwd: Path, **env: str) -> subprocess.CompletedProcess:
    return run_in(venv, ["-m", "pinftc.cli", *args], cwd, **env)


def test_the_installed_example_runs_by_name_with_its_class_defaults(
    venv: Path, tmp_path: Path
) -> None:
    marker = tmp_path / "spy-imported"
    proc = cli(
        venv,
        ["run", "--robot", "two_link", "--controller", "my_pd", "--duration", "0.2"]
        + ["--out", "out", "--no-html", "--no-fail"],
        tmp_path,
        PINFTC_SPY_MARKER=str(marker),
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    saved = json.loads((tmp_path / "out" / "scenario.json").read_text())
    (choice,) = saved["controllers"]
    assert choice == {"name": "my_pd", "preset": "default", "gains": {"kp": 400.0, "kd": 40.0}}
    assert "my_pd" in json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert not marker.exists()  # the other plugins of the group stayed unimported


def test_by_name_equals_the_class_itself_and_tune_and_scenario_files_see_it(
    venv: Path, tmp_path: Path
) -> None:
    (tmp_path / "pd.toml").write_text(
        textwrap.dedent(
            """\
            name = "pd"
            duration = 0.2
            [robot]
            name = "two_link"
            [controllers.my_pd]
            gains = { kp = 100.0 }
            """
        )
    )
    script = textwrap.dedent(
        """\
        import numpy as np
        import pinftc
        from pinftc.tuning import _preset_base, tune
        from my_pd import PDGravity, PDGravityGains

        scenario = pinftc.default_scenario("two_link", duration=0.2)
        by_name = pinftc.simulate(scenario, "my_pd")
        direct = pinftc.simulate(scenario, PDGravity(scenario.nominal, PDGravityGains()))
        assert np.array_equal(by_name.tau, direct.tau) and by_name.tau.shape[0] > 10
        assert by_name.controller["name"] == "my_pd"
        sf = pinftc.load_scenario_file("pd.toml")
        (choice,) = sf.controllers
        assert choice.gains == PDGravityGains(kp=100.0), choice
        assert _preset_base("my_pd") == ("default", PDGravityGains())
        best = tune(sf, "my_pd", trials=2, seed=0, out="tuned", figure=False)
        assert isinstance(best.gains, PDGravityGains) and best.trials == 2, best
        assert "[controllers.my_pd]" in open("tuned/best.toml").read()
        print("ok")
        """
    )
    proc = run_in(venv, ["-c", script], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().endswith("ok")


def test_a_campaign_worker_rebuilds_the_plugin_by_name(venv: Path, tmp_path: Path) -> None:
    (tmp_path / "c.toml").write_text(
        textwrap.dedent(
            """\
            name = "plugin-campaign"
            duration = 0.1
            controllers = ["my_pd", "ctc"]
            [base]
            robot = "two_link"
            [axes]
            "fault.kappa" = [0.1, 0.5]
            """
        )
    )
    proc = cli(venv, ["campaign", "c.toml", "--out", "camp", "--workers", "1"], tmp_path)
    assert "4 runs recorded" in proc.stdout, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "error" not in proc.stdout + proc.stderr


@pytest.mark.parametrize(
    ("name", "reason"),
    [
        ("my_broken", "ImportError: needs the frobnicator library"),
        ("not_a_controller", "not a subclass of pinftc.Controller"),
    ],
)
def test_a_plugin_that_cannot_be_used_is_one_line_exit_2(
    venv: Path, tmp_path: Path, name: str, reason: str
) -> None:
    proc = cli(venv, ["run", "--robot", "two_link", "--controller", name, "-q"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("pinftc run: error: controller plugin"), lines
    assert repr(name) in lines[0] and TEST_POINTS[name] in lines[0]
    assert "pinftc-test-plugins 0.1.0" in lines[0] and reason in lines[0]


def test_naming_another_controller_imports_no_plugin(venv: Path, tmp_path: Path) -> None:
    marker = tmp_path / "spy-imported"
    args = ["run", "--robot", "two_link", "--duration", "0.05", "--no-html", "--no-fail"]
    proc = cli(
        venv, [*args, "--controller", "ctc", "--out", "a"], tmp_path, PINFTC_SPY_MARKER=str(marker)
    )
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists()
    # the built-in ctc wins over the plugin's "ctc", and the warning names the package
    warning = [line for line in proc.stderr.splitlines() if "warning" in line]
    assert any("'ctc' is built in" in w and "pinftc-test-plugins 0.1.0" in w for w in warning)
    proc = cli(venv, [*args, "--controller", "nope"], tmp_path, PINFTC_SPY_MARKER=str(marker))
    assert proc.returncode == 2
    assert "unknown controller 'nope'" in proc.stderr
    assert all(n in proc.stderr for n in ("my_broken", "my_pd", "spy", "aftsmc"))
    assert not marker.exists()
    # naming it is the opt-in: then it is imported
    proc = cli(
        venv, [*args, "--controller", "spy", "--out", "b"], tmp_path, PINFTC_SPY_MARKER=str(marker)
    )
    assert proc.returncode == 0, proc.stderr
    assert marker.read_text() == "imported"


# ------------------------------------------------------------- in process, no install


@pytest.fixture
def points(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, metadata.EntryPoint]:
    """The group replaced by entry points on modules in ``tmp_path`` (no distribution)."""
    (tmp_path / "plug_good.py").write_text((EXAMPLE / "my_pd.py").read_text())
    (tmp_path / "plug_bad.py").write_text("import plug_missing_dependency\n")
    (tmp_path / "plug_wrong.py").write_text(
        "from my_pd_twin import PDGravity\n\nclass Wrong(PDGravity):\n    name = 'other'\n"
    )
    (tmp_path / "my_pd_twin.py").write_text((EXAMPLE / "my_pd.py").read_text())
    monkeypatch.syspath_prepend(str(tmp_path))
    for module in ("plug_good", "plug_bad", "plug_wrong", "my_pd_twin"):
        monkeypatch.delitem(sys.modules, module, raising=False)  # fresh for each test
    found = {
        name: metadata.EntryPoint(name, value, registry.ENTRY_POINT_GROUP)
        for name, value in {
            "my_pd": "plug_good:PDGravity",
            "bad": "plug_bad:X",
            "wrong": "plug_wrong:Wrong",
        }.items()
    }
    monkeypatch.setattr(registry, "_entry_points", lambda: found)
    monkeypatch.setattr(registry, "_loaded", {})
    return found


def test_names_list_plugins_without_importing_them(points) -> None:
    assert registry.plugin_names() == ["bad", "my_pd", "wrong"]
    assert registry.controller_names() == sorted([*pinftc.CONTROLLERS, "bad", "my_pd", "wrong"])
    assert registry.is_controller_name("bad") and not registry.is_controller_name("nope")
    assert "plug_bad" not in sys.modules and "plug_good" not in sys.modules
    with pytest.raises(UnknownControllerError) as info:
        pinftc.make_controller("nope", pinftc.load_robot("two_link"))
    assert info.value.choices == registry.controller_names()


def test_make_controller_by_plugin_name(points) -> None:
    arm = pinftc.load_robot("two_link")
    controller = pinftc.make_controller("my_pd", arm, {"kp": 9.0})
    assert type(controller).__module__ == "plug_good"
    q, v = np.array([0.3, -0.2]), np.array([0.1, 0.4])
    e1, e2 = np.array([0.01, -0.02]), np.array([0.5, 0.0])
    tau, _ = controller.torque(0.0, q, v, e1, e2, np.zeros(2), np.zeros(0))
    # truth: the gravity torque from Pinocchio's RNEA at rest, minus the PD terms
    gravity = pinftc.load_robot("two_link")
    import pinocchio as pin

    g = pin.rnea(gravity.model, gravity.model.createData(), q, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(tau, g - 9.0 * e1 - 40.0 * e2, rtol=1e-12, atol=1e-12)
    assert pinftc.defaults.controller_defaults("my_pd", arm)[1] == "default"


def test_plugin_errors_are_typed_and_one_line(points) -> None:
    arm = pinftc.load_robot("two_link")
    with pytest.raises(PluginError) as info:
        pinftc.make_controller("bad", arm)
    message = str(info.value)
    assert "\n" not in message and info.value.package == "an unknown package"
    assert "'bad' (plug_bad:X" in message and "ModuleNotFoundError" in message
    with pytest.raises(PluginError, match=r"Wrong\.name is 'other', not the entry point's"):
        pinftc.make_controller("wrong", arm)


def test_a_scenario_file_naming_a_broken_plugin_lists_it(points, tmp_path: Path) -> None:
    file = tmp_path / "s.toml"
    file.write_text('[robot]\nname = "two_link"\n[controllers.bad]\n[controllers.my_pd]\n')
    with pytest.raises(ScenarioError) as info:
        pinftc.load_scenario_file(file)
    (problem,) = info.value.problems
    assert problem == (
        "controllers.bad is the controller plugin plug_bad:X (from an unknown package), which "
        "cannot be used: ModuleNotFoundError: No module named 'plug_missing_dependency'"
    )


def test_a_plugin_shadowing_a_built_in_name_warns(monkeypatch) -> None:
    point = metadata.EntryPoint("ctc", "nowhere:Nothing", registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "_entry_points", lambda: {"ctc": point})
    shadowed = r"'ctc' is built in; the plugin .* \(nowhere:Nothing\) is not used"
    with pytest.warns(PinftcWarning, match=shadowed):
        assert registry.controller_class("ctc") is pinftc.controllers.ComputedTorque


def test_tune_and_campaign_naming_a_broken_plugin_stop_with_its_name(
    venv: Path, tmp_path: Path
) -> None:
    (tmp_path / "c.toml").write_text(
        'name = "c"\nduration = 0.1\ncontrollers = ["my_broken"]\n[base]\nrobot = "two_link"\n'
    )
    tune = ["tune", "paper-two-link", "--controller", "my_broken", "--out", "t", "--trials", "1"]
    proc = cli(venv, tune, tmp_path)
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("pinftc tune: error: controller plugin 'my_broken' ")
    assert "ImportError: needs the frobnicator library" in line
    # a campaign file lists it among its problems, as it lists any other
    proc = cli(venv, ["campaign", "c.toml", "--out", "camp", "--workers", "1"], tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "pinftc campaign: error: 1 problem(s) in c.toml:",
        "  - point (): controller plugin 'my_broken' (pinftc_broken:Broken, from "
        "pinftc-test-plugins 0.1.0) cannot be used: ImportError: needs the frobnicator library",
    ]


def test_a_package_put_on_sys_path_later_is_found(tmp_path: Path, monkeypatch) -> None:
    """The metadata is read again when sys.path changes (a long process, the docs build)."""
    assert "late_pd" not in registry.controller_names()  # read (and cached) before
    (tmp_path / "late_pd.py").write_text(
        (EXAMPLE / "my_pd.py").read_text().replace('"my_pd"  #', '"late_pd"  #')
    )
    info = tmp_path / "late_pd-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: late-pd\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[pinftc.controllers]\nlate_pd = late_pd:PDGravity\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    arm = pinftc.load_robot("two_link")
    assert pinftc.make_controller("late_pd", arm).gains.to_dict() == {"kp": 400.0, "kd": 40.0}
    monkeypatch.undo()
    with pytest.raises(UnknownControllerError):
        pinftc.make_controller("late_pd", arm)
