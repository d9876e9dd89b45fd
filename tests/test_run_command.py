"""``pinftc run``: the run folder, comparisons, the default scenario, and bad input."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.cli import main


def run_cli(*argv: str) -> int:
    return main(["run", *argv])


def test_paper_file_under_two_controllers(tmp_path: Path, capsys) -> None:
    out = tmp_path / "paper"
    rc = run_cli(
        "paper-two-link", "-c", "aftsmc", "-c", "ctc", "--duration", "0.5",
        "--out", str(out), "--no-html", "-q", "--no-fail",
    )  # fmt: skip
    assert rc == 0
    printed = capsys.readouterr().out
    assert "aftsmc" in printed and "ctc" in printed and str(out) in printed
    files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert files == [
        ".pinftc-output",  # the marker that lets --force replace this folder later
        "metrics.json",
        "runs/aftsmc.json",
        "runs/aftsmc.npz",
        "runs/ctc.json",
        "runs/ctc.npz",
        "scenario.json",
        "versions.json",
    ]
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"aftsmc", "ctc"}
    for name in ("aftsmc", "ctc"):
        saved = pinftc.Result.load(out / "runs" / name)
        assert saved.t[-1] == pytest.approx(0.5)
        assert saved.controller["name"] == name
        recomputed = saved.metrics().values
        for key, value in metrics[name].items():
            if value is None:
                assert np.isnan(recomputed[key])
            else:
                assert value == pytest.approx(recomputed[key])
    scenario = json.loads((out / "scenario.json").read_text())
    assert scenario["name"] == "paper-two-link" and scenario["duration"] == 0.5
    assert [c["name"] for c in scenario["controllers"]] == ["aftsmc", "ctc"]
    assert scenario["controllers"][0]["preset"] == "paper"
    versions = json.loads((out / "versions.json").read_text())
    assert {"pinftc", "pin", "numpy"} <= set(versions)


def test_default_scenario_for_a_robot_with_figures_and_playback(tmp_path: Path) -> None:
    out = tmp_path / "ur5"
    rc = run_cli("--robot", "ur5", "--duration", "0.4", "--out", str(out), "--plot", "-q")
    assert rc == 0
    assert (out / "runs" / "aftsmc.npz").is_file()
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        "ur5-default-control.png",
        "ur5-default-errors.png",
        "ur5-default-tracking.png",
    ]
    page = (out / "viewer" / "aftsmc.html").read_text()
    assert page.lstrip().lower().startswith("<!doctype html") or "<html" in page[:500].lower()
    scenario = json.loads((out / "scenario.json").read_text())
    assert scenario["robot"]["name"] == "ur5" and scenario["saturation"] == [150.0] * 3 + [28.0] * 3
    assert scenario["controllers"][0]["preset"] == "heuristic"


def test_progress_goes_to_stderr(tmp_path: Path, capsys) -> None:
    assert run_cli("--robot", "two_link", "--duration", "0.2", "--out", str(tmp_path / "p"),
                   "--no-html") == 0  # fmt: skip
    captured = capsys.readouterr()
    assert "aftsmc: 100%" in captured.err and "100%" not in captured.out


def test_existing_folder_needs_force(tmp_path: Path, capsys) -> None:
    out = tmp_path / "x"
    args = ("--robot", "two_link", "--duration", "0.1", "--out", str(out), "--no-html", "-q")
    assert run_cli(*args) == 0
    first = (out / "runs" / "aftsmc.npz").stat().st_mtime_ns
    assert run_cli(*args) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    assert run_cli(*args, "--force") == 0
    assert (out / "runs" / "aftsmc.npz").stat().st_mtime_ns >= first


def test_a_diverging_run_is_saved_and_exits_1(tmp_path: Path, capsys) -> None:
    scenario = tmp_path / "wild.toml"
    scenario.write_text(
        textwrap.dedent(
            """
            duration = 1.0
            velocity_bound = 0.01
            [robot]
            name = "two_link"
            [initial]
            q = [0.5, 0.5]
            v = [0.0, 0.0]
            """
        )
    )
    out = tmp_path / "wild"
    assert run_cli(str(scenario), "--out", str(out), "--no-html", "-q") == 1
    captured = capsys.readouterr()
    assert "diverged" in captured.err and "diverged" in captured.out
    saved = pinftc.Result.load(out / "runs" / "aftsmc")
    assert saved.status == "diverged" and saved.t[-1] < 1.0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("--robot", "pandaa"), "unknown robot 'pandaa'; valid choices: "),
        (("missing.toml",), "'missing.toml' is not a shipped scenario name"),
        ((), "a scenario file, or --robot NAME"),
        (("paper-two-link", "-c", "pid"), "unknown controller 'pid'; valid choices: aftsmc"),
        (("--robot", "two_link", "--duration", "-1"), "--duration must be a finite number > 0"),
        (("--robot", "tests/data/branched.urdf"), "branched"),
        (
            ("--robot", "two_link", "--package-dir", "/nonexistent-pinftc-dir"),
            "--package-dir must be an existing folder, got '/nonexistent-pinftc-dir'",
        ),
    ],
)
def test_bad_input_is_one_message_and_exit_2(tmp_path: Path, capsys, argv, message) -> None:
    rc = run_cli(*argv, "--out", str(tmp_path / "o"), "--no-html", "-q")
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("pinftc run: error: ") and message in err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_bad_scenario_file_lists_every_problem(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('step = -1\n[robot]\nname = "two_link"\n[[faults]]\nkind = "bias"\nonset = -2\n')
    assert run_cli(str(bad), "--out", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err
    assert "3 problem(s)" in err
    for line in ("step must be > 0", "faults[0].onset must be >= 0", "faults[0].bias is required"):
        assert line in err


def test_reference_limit_warning_is_printed(tmp_path: Path, capsys) -> None:
    f = tmp_path / "far.toml"
    f.write_text(
        'duration = 0.3\n[robot]\nname = "panda"\n[reference]\nkind = "sinusoid"\n'
        "amplitude = [0, 0, 0, 3.0, 0, 0, 0]\nfrequency = 10.0\n"
    )
    # q_d moves joint 4 at ~30 rad/s, 14 x its URDF limit: the run is diverged by the speed
    # bound (S28, exit 1); this test is about the warning
    assert run_cli(str(f), "--out", str(tmp_path / "o"), "--no-html", "-q", "--no-fail") == 0
    err = capsys.readouterr().err
    assert "pinftc run: warning: reference leaves the limits of joint 'panda_joint4' at t = " in err


def test_help_shows_examples(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = capsys.readouterr().out
    assert "examples:" in text and "pinftc run --robot panda" in text and "--no-html" in text
    # The description is printed raw (no %-formatting): a single percent sign.
    assert "a 30 % loss of effectiveness" in " ".join(text.split()) and "%%" not in text


REPO = Path(__file__).resolve().parent.parent


def _help_examples() -> list[str]:
    from pinftc.commands import robots, run

    lines = []
    for module in (run, robots):
        assert module.EPILOG is not None
        for line in module.EPILOG.splitlines():
            command = line.split("#")[0].strip()
            if command.startswith("pinftc "):
                lines.append(command)
    return lines


@pytest.mark.parametrize("example", _help_examples())
def test_every_help_example_works(example: str, tmp_path: Path, monkeypatch, capsys) -> None:
    """Each example of `pinftc run --help` / `pinftc robots --help`, as printed.

    Run from the repository root (the own-URDF example uses its examples/ folder), with a
    short duration and the run folder in tmp_path.
    """
    argv = shlex.split(example)[1:]
    redirect = None
    if ">" in argv:
        at = argv.index(">")
        argv, redirect = argv[:at], tmp_path / argv[at + 1]
    if argv[0] == "run":
        for option, value in (("--out", str(tmp_path / "run")), ("--duration", "0.2")):
            if option in argv:
                argv[argv.index(option) + 1] = value
            else:
                argv += [option, value]
        argv.append("--no-fail")  # 0.2 s runs end outside the band (exit 3 otherwise)
    monkeypatch.chdir(REPO)
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "Traceback" not in captured.err and "error" not in captured.err
    if redirect is not None:
        assert json.loads(captured.out)  # `> robots.json`: valid JSON
    if argv[0] == "run":
        assert (tmp_path / "run" / "metrics.json").is_file()


def test_shipped_names_work_from_any_folder(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ("paper-two-link", "--duration", "0.1", "--out", "here", "--no-html", "-q", "--no-fail")
    assert run_cli(*argv) == 0
    assert (tmp_path / "here" / "runs" / "aftsmc.npz").is_file()


USER_FNS = """
import numpy as np

def push_fails(t, q, v):
    if t > 0.2:
        raise RuntimeError("sensor unplugged")
    return np.zeros(2)

def push_nan(t, q, v):
    return np.array([0.0, np.nan]) if t > 0.2 else np.zeros(2)
"""


@pytest.mark.parametrize(
    ("function", "reason"),
    [
        ("push_fails", "raised RuntimeError: sensor unplugged"),
        ("push_nan", r"returned a non-finite value: τ_d = \[0\.0, nan\]"),
    ],
)
def test_a_user_function_failing_mid_run_is_one_line_and_exit_2(
    tmp_path: Path, capsys, function: str, reason: str
) -> None:
    (tmp_path / "fns.py").write_text(USER_FNS)
    scenario = tmp_path / "push.toml"
    scenario.write_text(
        'duration = 0.5\n[robot]\nname = "two_link"\n'
        f'[disturbance]\nkind = "python"\nfunction = "fns.py:{function}"\n'
    )
    argv = (str(scenario), "--out", str(tmp_path / "o"), "--no-html", "-q", "--allow-python")
    assert run_cli(*argv) == 2
    err = capsys.readouterr().err
    pattern = (
        rf"pinftc run: error: disturbance function 'fns\.py:{function}' "
        rf"at t = 0\.2\d* s: {reason}\n"
    )
    assert re.fullmatch(pattern, err), err
    assert not (tmp_path / "o").exists()


def test_console_script_never_prints_a_traceback(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "pinftc.cli", "run", "--robot", str(tmp_path / "nope.urdf")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "does not exist" in proc.stderr


MY_ARM = Path(__file__).resolve().parent.parent / "examples" / "my_arm_description"


def test_own_urdf_with_package_dirs_gets_its_playback(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    urdf = str(MY_ARM / "urdf" / "my_arm.urdf")
    argv = ("--robot", urdf, "--package-dir", str(MY_ARM.parent), "--duration", "0.2", "-q")
    assert run_cli(*argv, "--out", str(out)) == 0
    assert (out / "viewer" / "aftsmc.html").is_file()
    scenario = json.loads((out / "scenario.json").read_text())
    assert scenario["robot"]["nq"] == 4 and scenario["robot"]["nv"] == 3


def test_playback_failure_is_a_warning_not_a_failed_run(tmp_path: Path, capsys) -> None:
    """Without package dirs the meshes cannot be found: the run is still written."""
    out = tmp_path / "nomesh"
    urdf = str(MY_ARM / "urdf" / "my_arm.urdf")
    assert run_cli("--robot", urdf, "--duration", "0.2", "-q", "--out", str(out)) == 0
    assert "warning: no 3-D playback for aftsmc" in capsys.readouterr().err
    assert (out / "runs" / "aftsmc.npz").is_file() and not (out / "viewer").exists()
