"""``pinftc reproduce`` (pinftc/reproduce.py, report.py, commands/reproduce.py) on short runs.

The paper's fault is at 5 s; these runs last 0.4 s with the fault moved to 0.2 s
(``--fault-onset``) so the post-fault metrics and the fault markers are exercised.
"""

from __future__ import annotations

import json
import math
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from _truths import PAPER_REF, Direct

import pinftc
from pinftc import PinftcError, Result, cli
from pinftc.errors import OutputError
from pinftc.metrics import METRIC_DEFINITIONS
from pinftc.reproduce import (
    COMPARED_CONTROLLERS,
    EXPERIMENTS,
    PAPER_TABLE2,
    TUNED_KEY,
    UnknownExperimentError,
    reproduce,
)

SHORT = ["--duration", "0.4", "--fault-onset", "0.2"]
METRIC_KEYS = {
    "convergence_time_e1",
    "convergence_time_e2",
    "steady_state_error_e1",
    "steady_state_error_e2",
    "peak_u1",
    "peak_u2",
    "post_fault_steady_state_error_e1",
    "post_fault_steady_state_error_e2",
    "iae_e1",
    "control_energy",
    "chattering_index",
}


def no_nan(text: str) -> object:
    def reject(token: str) -> None:
        raise AssertionError(f"non-JSON constant {token} in output")

    return json.loads(text, parse_constant=reject)


@pytest.fixture(scope="module")
def full_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    """One CLI run with the tuned gains and the real viewer hook."""
    out = tmp_path_factory.mktemp("repro") / "out"
    code = cli.main(["reproduce", "--out", str(out), "--gains", "tuned", *SHORT])
    return out, code, (out / "report.md").read_text() if out.exists() else ""


def test_command_writes_every_file(full_run: tuple[Path, int, str]) -> None:
    out, code, _ = full_run
    assert code == 0
    keys = [*COMPARED_CONTROLLERS, TUNED_KEY]
    for name in ("report.md", "metrics.json", "scenario.json", "versions.json"):
        assert (out / name).is_file(), name
    for exp in EXPERIMENTS:
        for key in keys:
            with np.load(out / "runs" / exp / f"{key}.npz") as data:
                n = data["t"].shape[0]
                assert n == 801  # 0.4 s at h = 5e-4, plus t = 0
                for name in ("q", "v", "tau", "tau_applied", "e1", "e2"):
                    assert data[name].shape == (n, 2), name
            meta = no_nan((out / "runs" / exp / f"{key}.json").read_text())
            assert isinstance(meta, dict) and meta["status"] == "completed"
            assert (out / "viewer" / f"{exp}-{key}.html").stat().st_size > 1000
        for kind in ("tracking", "errors", "control"):
            assert (out / "figures" / f"{exp}-{kind}.png").read_bytes()[:4] == b"\x89PNG"
    versions = no_nan((out / "versions.json").read_text())
    assert isinstance(versions, dict) and versions["pinftc"] == pinftc.__version__
    assert not [p for p in out.parent.iterdir() if ".partial-" in p.name]


def test_metrics_json_layout_and_values(full_run: tuple[Path, int, str]) -> None:
    out, _, _ = full_run
    metrics = no_nan((out / "metrics.json").read_text())
    assert isinstance(metrics, dict)
    assert sorted(metrics) == sorted(EXPERIMENTS)
    for exp, runs in metrics.items():
        assert sorted(runs) == sorted([*COMPARED_CONTROLLERS, TUNED_KEY])
        for key, values in runs.items():
            assert set(values) >= METRIC_KEYS
            # the same numbers as recomputed from the saved arrays (JSON has neither NaN nor
            # inf: undefined is null, a detection_delay of a fault never detected "inf")
            recomputed = Result.load(out / "runs" / exp / key).metrics().values
            for metric, value in recomputed.items():
                if math.isnan(value):
                    assert values[metric] is None, (exp, key, metric)
                elif math.isinf(value):
                    assert values[metric] == ("inf" if value > 0 else "-inf"), (exp, key, metric)
                else:
                    assert values[metric] == pytest.approx(value, rel=1e-12), (exp, key, metric)
    # the fault at 0.2 s is inside the run: a post-fault window exists
    assert metrics["paper"]["aftsmc"]["post_fault_steady_state_error_e1"] is not None


def test_the_two_experiments_differ_only_in_fault_rate(full_run: tuple[Path, int, str]) -> None:
    out, _, _ = full_run
    doc = no_nan((out / "scenario.json").read_text())
    assert isinstance(doc, dict)
    exps = doc["experiments"]
    assert exps["paper"]["scenario"]["faults"][0]["rate"] == 1.0
    assert exps["fault-rate-x10"]["scenario"]["faults"][0]["rate"] == 10.0
    assert exps["paper"]["scenario"]["faults"][0]["onset"] == 0.2
    assert doc["controllers"][TUNED_KEY]["gains"] == pinftc.AFTSMCGains.tuned().to_dict()
    assert doc["controllers"]["aftsmc"]["gains"] == pinftc.AFTSMCGains.paper().to_dict()
    a = Result.load(out / "runs" / "paper" / "aftsmc")
    b = Result.load(out / "runs" / "fault-rate-x10" / "aftsmc")
    before = a.t < 0.2
    np.testing.assert_array_equal(a.tau[before], b.tau[before])  # same run before the fault
    assert not np.array_equal(a.tau_applied[~before], b.tau_applied[~before])


def test_report_content(full_run: tuple[Path, int, str]) -> None:
    _, _, report = full_run
    assert "reconstruction" in report.lower()
    assert "## Honest reading" in report and "not the paper's setting" in report
    for metric, per_controller in PAPER_TABLE2.items():
        for value in per_controller.values():
            assert f"| {value:g} |" in report, (metric, value)  # as printed in the paper
    for exp in EXPERIMENTS:
        for kind in ("tracking", "errors", "control"):
            assert f"](figures/{exp}-{kind}.png)" in report
        for key in [*COMPARED_CONTROLLERS, TUNED_KEY]:
            assert f"(viewer/{exp}-{key}.html)" in report
    for key in METRIC_DEFINITIONS:
        assert f"`{key}`:" in report
    assert "Item 6." in report and "Item 8." in report  # interpretations that apply (method §9)
    assert "## Tuned AFTSMC gains next to the paper's" in report
    for gain in ("k5", "gamma0", "t_min", "epsilon"):  # every controller's parameters
        assert f"| `{gain}` |" in report


def section(report: str, heading: str) -> str:
    """The text of one ``## heading`` section of the report."""
    start = report.index(f"## {heading}")
    end = report.find("\n## ", start + 3)
    return report[start : end if end >= 0 else None]


def bullet(text: str, title: str) -> str:
    """The one bullet line starting with ``* **title``."""
    (line,) = [ln for ln in text.splitlines() if ln.startswith(f"* **{title}")]
    return line


def test_tuned_table_has_every_metric_with_the_right_verdict(
    full_run: tuple[Path, int, str],
) -> None:
    out, _, report = full_run
    metrics = no_nan((out / "metrics.json").read_text())
    assert isinstance(metrics, dict)
    tuned = section(report, "Tuned AFTSMC gains next to the paper's")
    for exp in EXPERIMENTS:
        paper, ours = metrics[exp]["aftsmc"], metrics[exp][TUNED_KEY]
        block = tuned[tuned.index(f"Experiment `{exp}`") :]
        for metric in paper:  # every metric, the ones that got worse included
            (row,) = [ln for ln in block.splitlines() if ln.startswith(f"| `{metric}` |")][:1]
            verdict = row.rstrip(" |").rsplit("| ", 1)[1]
            a, b = paper[metric], ours[metric]
            if a is None or b is None or isinstance(a, str) or isinstance(b, str):  # NaN, inf
                assert verdict == "n/a", (exp, metric)
            elif b < a:
                assert verdict.startswith("better"), (exp, metric, row)
            elif b > a:
                assert verdict.startswith("**worse**"), (exp, metric, row)
            else:
                assert verdict == "same", (exp, metric, row)


def test_report_names_the_gain_sets_and_words_the_ranking(full_run: tuple[Path, int, str]) -> None:
    _, _, report = full_run
    assert "`aftsmc`: AFTSMC (paper gains)" in report
    assert "`aftsmc-tuned`: AFTSMC (tuned gains)" in report
    ranking = bullet(report, "Ranking.")
    assert "the largest peak torque" in ranking and "smallest convergence time" in ranking
    assert "is best on" not in report
    # the settling reading lists exactly the gains the tuned set changes
    settling = bullet(report, "What sets AFTSMC's settling.")
    paper, tuned = pinftc.AFTSMCGains.paper().to_dict(), pinftc.AFTSMCGains.tuned().to_dict()
    changes = settling.split("The tuned gains change ", 1)[1].rstrip(".").split(", ")
    symbols = {"alpha": "α", "beta": "β", "c1": "c1", "c2": "c2", "epsilon": "ε", "k": "k"}
    expected = [
        f"{symbols[k]} {paper[k]:.4g} → {tuned[k]:.4g}" for k in symbols if paper[k] != tuned[k]
    ]
    assert changes == expected


def test_report_compares_peaks_with_the_effort_limits(full_run: tuple[Path, int, str]) -> None:
    """The controllers named over the limits are those whose saved |tau| exceeds the URDF's."""
    out, _, report = full_run
    limits = pinftc.load_robot("two_link").effort_limit
    assert limits.tolist() == [1500.0, 500.0]  # the shipped URDF
    line = bullet(section(report, "Honest reading"), "Effort limits.")
    assert "1500 N m on `joint1`" in line and "500 N m on `joint2`" in line
    assert "Saturation is off" in line
    above = line.split("above them:", 1)[1].split("Within them:", 1)[0]
    for key in [*COMPARED_CONTROLLERS, TUNED_KEY]:
        tau = Result.load(out / "runs" / "paper" / key).tau
        over = np.max(np.abs(tau), axis=0) > limits
        assert (f"`{key}`" in above) == bool(np.any(over)), key
    # AFTSMC with the paper's gains peaks at t = 0: S13 written out (tests/_truths.Direct) at
    # q = (0.5, 0.5), q̇ = 0, the paper reference (S4), paper gains (§7), nominal = 0.98 × plant
    direct = Direct(
        pinftc.load_robot("two_link").scaled(0.98), 0.02, 200.0, 0.9, 10.0, 0.1, 0.01, 0.5, 1.0, 1.0
    )
    q0, v0 = np.array([0.5, 0.5]), np.zeros(2)
    qd0, vd0, ad0 = PAPER_REF(0.0)
    tau0 = direct.torque(q0, v0, q0 - qd0, v0 - vd0, ad0, np.zeros(2))
    assert abs(tau0[0]) > limits[0] and abs(tau0[1]) <= limits[1]
    assert f"`aftsmc` (u1 {abs(tau0[0]):.4g} > 1500 N m)" in line


def test_report_reads_after_the_fault_and_warns_of_windup(full_run: tuple[Path, int, str]) -> None:
    out, _, report = full_run
    metrics = no_nan((out / "metrics.json").read_text())
    assert isinstance(metrics, dict)
    line = bullet(section(report, "Honest reading"), "After the fault")
    for key, values in metrics["paper"].items():
        peak = values["post_fault_peak_e1"]
        e1 = Result.load(out / "runs" / "paper" / key).e1
        t = Result.load(out / "runs" / "paper" / key).t
        assert peak == pytest.approx(np.max(np.abs(e1[t >= 0.2])), rel=1e-12)
        assert f"`{key}` peak {peak:.4g} rad after the onset" in line
    windup = bullet(report, "Saturation and windup.")
    assert "u_sw (S11) and ρ̂ (S12)" in windup and "anti-windup" in windup
    assert "Ref. [27]'s w (S18)" in windup


def quick_report(tmp_path: Path, controllers: list[str], **options: object) -> str:
    reproduce(
        tmp_path / "out", experiments=["paper"], controllers=controllers, duration=0.05,
        html=False, figures=False, **options,  # type: ignore[arg-type]
    )  # fmt: skip
    return (tmp_path / "out" / "report.md").read_text()


def test_reading_follows_the_controllers_that_ran(tmp_path: Path) -> None:
    """With ctc and smc only, nothing speaks of Refs. [25]/[27] or AFTSMC."""
    report = quick_report(tmp_path / "a", ["ctc", "smc"])
    reading = section(report, "Honest reading")
    for name in ("Ref. [25]", "Ref. [27]", "Refs. [25]", "AFTSMC"):
        assert name not in reading, name
    chattering = bullet(reading, "Chattering")
    assert "sat(s/Φ) (S22)" in chattering and "(S21) has no switching term" in chattering
    assert "None of the paper's three controllers" in reading
    assert "windup" not in reading  # no integral state in ctc or smc
    # only Ref. [25]: its mechanism, one reconstruction, no AFTSMC reasons
    reading = section(quick_report(tmp_path / "b", ["ref25"]), "Honest reading")
    chattering = bullet(reading, "Chattering")
    assert "Ref. [25] puts sign(s) straight into the torque (S16)" in chattering
    assert "its command switches" in chattering and "Ref. [27]" not in chattering
    assert "AFTSMC" not in chattering
    assert "1. Ref. [25] is a reconstruction" in reading
    assert "λ = 0.9" not in reading.split("Likely reasons", 1)[1]


def test_a_run_without_fault_says_so(tmp_path: Path) -> None:
    """0.05 s with the paper's fault at 5 s: post-fault metrics are undefined (null)."""
    report = quick_report(tmp_path, ["aftsmc"])
    metrics = no_nan((tmp_path / "out" / "metrics.json").read_text())
    assert isinstance(metrics, dict)
    values = metrics["paper"]["aftsmc"]
    for key in ("post_fault_steady_state_error_e1", "post_fault_steady_state_error_e2",
                "post_fault_peak_e1"):  # fmt: skip
        assert values[key] is None, key
    line = bullet(section(report, "Honest reading"), "After the fault")
    assert "no fault in this run" in line


def test_tuned_gains_always_run_beside_the_paper_gains(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    options = dict(experiments=["paper"], duration=0.05, html=False, figures=False)
    only_ref = reproduce(tmp_path / "a", gains="tuned", controllers=["ref25"], **options)  # type: ignore[arg-type]
    assert only_ref.controllers == ["aftsmc", TUNED_KEY, "ref25"]
    assert only_ref.runs["paper"]["aftsmc"].result.controller["gains"] == (
        pinftc.AFTSMCGains.paper().to_dict()
    )
    later = reproduce(tmp_path / "b", gains="tuned", controllers=["ref25", "aftsmc"], **options)  # type: ignore[arg-type]
    assert later.controllers == ["ref25", "aftsmc", TUNED_KEY]
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "with the paper's gains, even if --controller leaves aftsmc out" in help_text


def test_same_inputs_give_byte_identical_files(tmp_path: Path) -> None:
    options = dict(duration=0.3, fault_onset=0.1, html=True)
    first = reproduce(tmp_path / "a", **options)  # type: ignore[arg-type]
    second = reproduce(tmp_path / "b", **options)  # type: ignore[arg-type]
    assert first.files == second.files
    # ... + one playback page and one detector residual figure (S25) per run
    # (the first 1: the .pinftc-output marker that lets --force replace the folder)
    assert len(first.files) == 1 + 4 + 2 * 3 * 2 + 2 * 3 + 2 * 3 + 2 * 3
    assert ".pinftc-output" in first.files
    for rel in first.files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = cli.main(["reproduce", *argv])
    return code, capsys.readouterr().err


def test_unknown_experiment_lists_the_valid_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run_cli(["--out", str(tmp_path / "x"), "--experiment", "paperr"], capsys)
    assert code == 2
    assert err.strip().splitlines() == [
        "pinftc reproduce: error: unknown experiment 'paperr'; valid choices: fault-rate-x10, paper"
    ]
    assert list(tmp_path.iterdir()) == []


def test_unknown_controller_lists_the_valid_ones(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run_cli(["--out", str(tmp_path / "x"), "--controller", "pid"], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "unknown controller 'pid'" in err
    for name in ("aftsmc", "ref25", "ref27", "smc"):
        assert name in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--gains", "best"], "gains must be one of paper, tuned"),
        (["--duration", "-1"], "duration must be a finite number of seconds > 0"),
        (["--duration", "nan"], "duration must be a finite number of seconds > 0"),
        (["--duration", "1e-4"], "duration must be at least one integration step (0.0005 s)"),
        (["--fault-onset", "-0.5"], "fault_onset must be a finite number of seconds >= 0"),
    ],
)
def test_bad_values_are_one_line_errors(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, err = run_cli(["--out", str(tmp_path / "x"), *argv], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err
    assert list(tmp_path.iterdir()) == []


QUICK = ["--experiment", "paper", "--controller", "ctc", "--duration", "0.05", "--no-html"]


def test_non_empty_folder_is_refused_unless_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    code, err = run_cli(["--out", str(out), *QUICK], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "not empty" in err and "--force" in err
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging left behind
    # --force replaces only a folder pinftc wrote: not this one
    code, err = run_cli(["--out", str(out), "--force", *QUICK], capsys)
    assert code == 2 and "was not written by pinftc" in err and ".pinftc-output" in err
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    (out / "precious.txt").unlink()
    assert run_cli(["--out", str(out), *QUICK], capsys)[0] == 0  # empty: no --force needed
    (out / "report.md").write_text("stale")
    code, _ = run_cli(["--out", str(out), "--force", *QUICK], capsys)
    assert code == 0
    assert (out / "report.md").read_text() != "stale"
    assert (out / "report.md").is_file() and (out / "runs" / "paper" / "ctc.npz").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_unwritable_folder_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file, not a folder")
    code, err = run_cli(["--out", str(blocker / "out"), *QUICK], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and str(blocker) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_failure_midway_leaves_nothing_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pinftc import plotting

    def broken(*args: object, **kwargs: object) -> None:
        raise OutputError("disk full (simulated)")

    monkeypatch.setattr(plotting, "comparison_figures", broken)
    with pytest.raises(PinftcError, match="disk full"):
        reproduce(tmp_path / "out", experiments=["paper"], controllers=["ctc"], duration=0.05)
    assert list(tmp_path.iterdir()) == []


def test_viewer_hook_uses_the_viewer_when_present(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[tuple[str, object]] = []

    def record_html(
        result: Result, path: Path, *, robot: object = None, geometry: str = "visual"
    ) -> Path:
        assert geometry == "auto"
        calls.append((Path(path).name, robot))
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(f"<html>{result.controller['name']}</html>")
        return Path(path)

    fake = types.ModuleType("pinftc.viewer")
    fake.record_html = record_html  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "pinftc.viewer", fake)
    summary = reproduce(
        tmp_path / "out", experiments=["paper"], controllers=["ctc", "smc"], duration=0.05,
        figures=False,
    )  # fmt: skip
    assert [name for name, _ in calls] == ["paper-ctc.html", "paper-smc.html"]
    assert all(robot is summary.scenarios["paper"].robot for _, robot in calls)
    assert (tmp_path / "out" / "viewer" / "paper-smc.html").read_text() == "<html>smc</html>"
    assert summary.viewer_files == ["viewer/paper-ctc.html", "viewer/paper-smc.html"]


def test_viewer_hook_is_skipped_with_a_note_when_absent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "pinftc.viewer", None)  # import raises ModuleNotFoundError
    summary = reproduce(
        tmp_path / "out", experiments=["paper"], controllers=["ctc"], duration=0.05,
        figures=False,
    )  # fmt: skip
    assert summary.viewer_files == []
    assert not (tmp_path / "out" / "viewer").exists()
    report = (tmp_path / "out" / "report.md").read_text()
    assert "skipped: pinftc.viewer is not available" in report


def test_progress_reaches_one_and_never_goes_back(tmp_path: Path) -> None:
    seen: list[float] = []
    reproduce(
        tmp_path / "out", controllers=["ctc"], duration=0.05, html=False, figures=False,
        progress=lambda message, fraction: seen.append(fraction),
    )  # fmt: skip
    assert seen[-1] == 1.0
    assert all(b >= a for a, b in zip(seen, seen[1:], strict=False))


def test_unknown_experiment_error_type() -> None:
    with pytest.raises(UnknownExperimentError) as exc:
        reproduce(experiments=["nope"])
    assert exc.value.choices == sorted(EXPERIMENTS)


def test_default_output_folder_is_new_and_under_the_current_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    code = cli.main(["reproduce", *QUICK])
    assert code == 0
    (made,) = list(tmp_path.iterdir())
    assert made.name.startswith("pinftc-reproduce-") and (made / "report.md").is_file()
    assert f"wrote {made.resolve()}" in capsys.readouterr().out


def test_progress_line_is_redrawn_in_place_on_a_terminal() -> None:
    import io

    from pinftc.commands.reproduce import _Progress

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Terminal()
    progress = _Progress(stream)
    progress("simulating paper / aftsmc", 0.0)
    progress("done", 1.0)
    progress.close()
    text = stream.getvalue()
    assert text.count("\r") == 2 and "100%" in text and text.endswith("\n")
    assert "\n" not in text[:-1]  # one line, redrawn


# The physical unit of every metric the report tabulates (docs/method.md section 8).
METRIC_UNITS = {
    "convergence_time_e1": "s",
    "convergence_time_e2": "s",
    "steady_state_error_e1": "rad",
    "steady_state_error_e2": "rad/s",
    "post_fault_steady_state_error_e1": "rad",
    "post_fault_steady_state_error_e2": "rad/s",
    "post_fault_peak_e1": "rad",
    "peak_u1": "N m",
    "peak_u2": "N m",
    "iae_e1": "rad s",
    "rms_e1": "rad",
    "control_energy": "N^2 m^2 s",
    "chattering_index": "N m/s",
    "saturation_duty": "1",
    "detection_delay": "s",
    "false_alarm": "1",
    "isolation_correct": "1",
}


def test_every_metric_table_gives_each_metrics_unit(full_run: tuple[Path, int, str]) -> None:
    """Issue 8 item 18: the 'every metric' and tuned tables had no units."""
    out, _, report = full_run
    metrics = no_nan((out / "metrics.json").read_text())
    assert isinstance(metrics, dict)
    for heading in ("Every metric, every run", "Tuned AFTSMC gains next to the paper's"):
        text = section(report, heading)
        for exp in EXPERIMENTS:
            keys = metrics[exp]["aftsmc"]
            assert set(keys) == set(METRIC_UNITS), exp  # the test knows every metric's unit
            header = [ln for ln in text.splitlines() if ln.startswith("| metric |")][0]
            assert header.split(" | ")[1] == "unit", heading
            for key in keys:
                rows = [ln for ln in text.splitlines() if ln.startswith(f"| `{key}` |")]
                assert rows, (heading, key)
                for row in rows:
                    assert row.split(" | ")[1] == METRIC_UNITS[key], (heading, row)


def test_report_says_the_paper_arm_limits_are_pinftcs_choice(
    full_run: tuple[Path, int, str],
) -> None:
    """Issue 8 item 18: 1500/500 N m were called 'the robot's URDF effort limits' as if given."""
    _, _, report = full_run
    line = bullet(section(report, "Honest reading"), "Effort limits.")
    assert "The paper gives no effort limits." in line
    assert "are pinftc's choice for the paper arm" in line
    assert "1500 N m on `joint1`" in line and "500 N m on `joint2`" in line
    method = (Path(__file__).resolve().parent.parent / "docs" / "method.md").read_text()
    assert "**pinftc's choice** for the paper arm" in method
