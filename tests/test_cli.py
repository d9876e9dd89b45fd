"""The command-line dispatcher (pinftc/cli.py): help, unknown commands, error exit codes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from pinftc import cli


def test_help_lists_every_built_subcommand_with_examples(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in cli.COMMANDS:
        assert name in out
    assert "examples:" in out


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_every_subcommand_has_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main([name, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: pinftc " + name in out
    assert "examples:" in out


def test_no_command_prints_help_and_fails(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([]) == 2
    assert "usage: pinftc" in capsys.readouterr().out


def test_unknown_command_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(["frobnicate"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_console_script_module_runs() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "pinftc.cli", "--version"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0
    assert proc.stdout.startswith("pinftc ")


def test_sigterm_leaves_no_partial_output(tmp_path) -> None:
    import signal
    import time

    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pinftc.cli", "reproduce", "--out", str(out), "--no-html"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".out.partial-*")) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert list(tmp_path.glob(".out.partial-*")), "the staging folder never appeared"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143
    assert "terminated" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_the_compiler_check_matches_only_numba_and_llvmlite_themselves() -> None:
    """pinftc living under a folder named numba (a conda env) is not numba's own code."""
    import numba

    def frame_of(filename: str):
        namespace: dict = {}
        exec(compile("import sys\nframe = sys._getframe()", filename, "exec"), namespace)
        return namespace["frame"]

    assert not cli._inside_compiler(frame_of("/opt/conda/envs/numba/lib/pinftc/engine.py"))
    assert not cli._inside_compiler(frame_of("/home/me/llvmlite/pinftc/cli.py"))
    own = str(Path(numba.__file__).resolve().parent / "core" / "dispatcher.py")
    assert cli._inside_compiler(frame_of(own))


def test_main_leaves_the_callers_alarm_alone(capsys) -> None:
    import signal

    fired = []
    previous = signal.signal(signal.SIGALRM, lambda *_: fired.append(True))
    try:
        signal.setitimer(signal.ITIMER_REAL, 30.0)
        assert cli.main(["robots"]) == 0
        remaining, _ = signal.getitimer(signal.ITIMER_REAL)
        assert 0 < remaining <= 30.0 and signal.getsignal(signal.SIGALRM) is not cli._terminate
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert not fired
