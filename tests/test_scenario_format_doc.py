"""docs/scenario-format.md against the parser: every documented fault kind, sensor fault,
``[detector]`` key and ``anti_windup`` value exists in pinftc/scenario_file.py with the
documented name, unit and default.

The documented tables are read from the document itself, so a key renamed on either side,
or a default changed in one place only, fails here. A file that uses every documented key
with non-default values is parsed, and each value is checked on the built objects and, for
the units, on what they do (the torque or reading they produce).
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.controllers.aftsmc import ANTI_WINDUP
from pinftc.faults import FAULT_KINDS
from pinftc.fdi import MomentumObserver
from pinftc.scenario_file import parse_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DOC = (Path(__file__).resolve().parent.parent / "docs" / "scenario-format.md").read_text()


def _table(heading: str) -> dict[str, list[str]]:
    """The key -> [default, meaning] rows of the first table after ``heading``; a row
    naming several keys (`a`, `b` / `c`) gives one entry per key, defaults split alike."""
    start = DOC.index(heading)
    rows: dict[str, list[str]] = {}
    seen = False
    for line in DOC[start:].splitlines()[1:]:
        if line.startswith("| `"):
            seen = True
            cells = [c.strip() for c in line.strip("|").split(" | ")]
            keys = re.findall(r"`([a-z_]+)`", cells[0])
            defaults = [d.strip() for d in cells[1].split(",")] if len(cells) > 2 else []
            for i, key in enumerate(keys):
                default = defaults[i] if len(defaults) == len(keys) else cells[1]
                rows[key] = [default, cells[-1]]
        elif seen and not line.startswith("|"):
            break
    return rows


FAULTS = _table("### `[[faults]]`")
DETECTOR = _table("### `[detector]`")


def _literal(cell: str) -> object:
    return tomllib.loads(f"x = {cell.strip('`')}")["x"]


def test_every_documented_fault_kind_is_a_parser_kind() -> None:
    documented = re.findall(r"`([a-z_]+)`", FAULTS["kind"][1])
    assert set(documented) == set(FAULT_KINDS) - {"custom"} | {"python"}
    for kind in documented:  # and the parser takes each one (by itself, defaults only)
        if kind in ("python", "intermittent", "bias"):
            continue  # need a required key: covered by the full file below
        sf = parse_scenario({"robot": {"name": "two_link"}, "faults": [{"kind": kind}]})
        assert sf.scenario.faults[0].kind == kind


def test_documented_keys_are_exactly_the_parsers() -> None:
    from pinftc.scenario_file import _OTHER_FAULT_KEYS

    parser = {"kind", "joints", "onset", "rate", "kappa", "bias", "function"}
    parser |= {k for keys in _OTHER_FAULT_KEYS.values() for k in keys}
    assert set(FAULTS) == parser
    fields = {f.name for f in dataclasses.fields(MomentumObserver)} | {"kind"}
    assert set(DETECTOR) == fields
    assert DETECTOR["kind"][0] == f'`"{MomentumObserver.kind}"`'


def test_documented_defaults_are_the_parsers() -> None:
    two_link = {"name": "two_link"}
    loe = parse_scenario({"robot": two_link, "faults": [{"kind": "loss_of_effectiveness"}]})
    fault = loe.scenario.faults[0]
    assert fault.joints is None and FAULTS["joints"][0] == '`"all"`'
    assert fault.onset == _literal(FAULTS["onset"][0])
    assert fault.rate == _literal(FAULTS["rate"][0])
    assert fault.kappa == _literal(FAULTS["kappa"][0])
    drift = parse_scenario({"robot": two_link, "faults": [{"kind": "drift"}]}).scenario.faults[0]
    assert drift.slope == _literal(FAULTS["slope"][0])
    assert FAULTS["cap"][0] == '`"inf"`' and math.isinf(drift.cap)
    sb = parse_scenario({"robot": two_link, "faults": [{"kind": "sensor_bias"}]})
    assert sb.scenario.faults[0].bias == 0.0 and "default 0" in FAULTS["bias"][1]
    assert sb.scenario.faults[0].velocity_bias == _literal(FAULTS["velocity_bias"][0])
    noise = parse_scenario({"robot": two_link, "faults": [{"kind": "sensor_noise"}]})
    for key in ("std", "velocity_std", "seed"):
        assert getattr(noise.scenario.faults[0], key) == _literal(FAULTS[key][0])
    ho = parse_scenario({"robot": two_link, "faults": [{"kind": "hard_over"}]})
    assert ho.scenario.faults[0].sign is None and "sign of τ(T_k⁻)" in FAULTS["sign"][0]
    det = parse_scenario({"robot": two_link, "detector": {}}).scenario.detector
    assert det == MomentumObserver()
    for key in ("gain", "threshold", "multiple", "dwell", "torque_floor"):
        assert getattr(det, key) == _literal(DETECTOR[key][0]), key
    assert det.calibration_start is None and "else 1 s" in DETECTOR["calibration_start"][0]


@pytest.mark.filterwarnings("ignore:AFTSMC lam")  # the paper preset's λ = 0.9
def test_anti_windup_values_are_the_parsers() -> None:
    row = re.search(r"anti_windup = \"(\w+)\".*?default `\"(\w+)\"`", DOC)
    assert row is not None
    assert set(row.groups()) == set(ANTI_WINDUP)
    for mode in ANTI_WINDUP:
        sf = parse_scenario(
            {"robot": {"name": "two_link"},
             "controllers": {"aftsmc": {"preset": "paper", "gains": {"anti_windup": mode}}}}
        )  # fmt: skip
        assert sf.controllers[0].build(sf.scenario.nominal).gains.anti_windup == mode
    assert pinftc.AFTSMCGains().anti_windup == row.group(2)


FULL = """
saturation = "urdf"
[robot]
name = "two_link"
[[faults]]
kind = "loss_of_effectiveness"
joints = ["joint1"]
onset = 0.5
rate = 4.0
kappa = 0.2
[[faults]]
kind = "bias"
joints = [1]
onset = 0.5
rate = "inf"
bias = 3.0
[[faults]]
kind = "python"
joints = "all"
onset = 0.25
rate = 2.0
function = "psi.py:psi"
[[faults]]
kind = "drift"
joints = ["joint2"]
onset = 1.0
slope = -2.0
cap = 0.5
[[faults]]
kind = "lock_in_place"
joints = ["joint1"]
onset = 3.0
[[faults]]
kind = "float"
joints = ["joint2"]
onset = 3.5
[[faults]]
kind = "hard_over"
joints = ["joint1"]
onset = 4.0
sign = -1
[[faults]]
kind = "intermittent"
windows = [[2.0, 2.5], [3.0, 3.25]]
fault = { kind = "lock_in_place", joints = ["joint2"], onset = 2.0 }
[[faults]]
kind = "intermittent"
period = 0.5
duty = 0.2
fault = { kind = "bias", joints = ["joint1"], onset = 1.0, bias = 1.5 }
[[faults]]
kind = "sensor_bias"
joints = ["joint1"]
onset = 0.1
bias = 0.01
velocity_bias = 0.02
[[faults]]
kind = "frozen"
joints = ["joint2"]
onset = 0.2
[[faults]]
kind = "sensor_noise"
joints = "all"
onset = 0.0
std = 1e-3
velocity_std = 2e-3
seed = 7
[detector]
kind = "momentum_observer"
gain = [30.0, 40.0]
threshold = [5.0, 6.0]
multiple = 4.0
calibration_start = 0.3
dwell = 3
torque_floor = 0.1
[controllers.aftsmc]
preset = "paper"
gains = { anti_windup = "conditional" }
"""


@pytest.mark.filterwarnings("ignore:AFTSMC lam")
def test_a_file_with_every_documented_key_parses_to_what_the_doc_says(tmp_path: Path) -> None:
    (tmp_path / "psi.py").write_text("def psi(t, q, v, tau):\n    return 0.1 * tau\n")
    data = tomllib.loads(FULL)
    used = {k for f in data["faults"] for k in f} | {
        k for f in data["faults"] if "fault" in f for k in f["fault"]
    }
    assert used == set(FAULTS)  # the file really uses every documented fault key
    assert set(data["detector"]) == set(DETECTOR)
    sf = parse_scenario(data, source=tmp_path / "all.toml", allow_python=True)
    scenario = sf.scenario
    kinds = [f.kind for f in scenario.faults]
    assert kinds == [{"python": "custom"}.get(f["kind"], f["kind"]) for f in data["faults"]]
    loe, bias, custom, drift, lock, flt, hard, win, per, sbias, frozen, noise = scenario.faults
    assert (loe.joints, loe.onset, loe.rate, loe.kappa) == (["joint1"], 0.5, 4.0, 0.2)
    assert (bias.joints, math.isinf(bias.rate), bias.bias) == ([1], True, [3.0, 3.0])
    assert (custom.onset, custom.rate) == (0.25, 2.0)
    assert lock.onset == 3.0 and flt.onset == 3.5 and hard.sign == -1
    assert win.windows == ((2.0, 2.5), (3.0, 3.25)) and win.inner.kind == "lock_in_place"
    assert (per.period, per.duty, per.inner.kind) == (0.5, 0.2, "bias")
    assert (noise.std, noise.velocity_std, noise.seed) == (1e-3, 2e-3, 7)
    det = scenario.detector
    assert (det.gain, det.threshold, det.multiple) == ([30.0, 40.0], [5.0, 6.0], 4.0)
    assert (det.calibration_start, det.dwell, det.torque_floor) == (0.3, 3, 0.1)
    assert sf.controllers[0].build(scenario.nominal).gains.anti_windup == "conditional"
    # units, on what the faults do: torques in N m, slopes in N m/s, readings in rad(/s)
    model = scenario.fault_model()
    limits = scenario.robot.effort_limit
    tau = np.array([10.0, 20.0])
    q, v = np.zeros(2), np.zeros(2)
    model.record_command(0.0, tau)
    # t = 1.5 s: loss (ω = 1 − e^{−4·1}) on joint1, bias 3 N m on joint 2, ψ = 0.1 τ ramping
    # (ω = 1 − e^{−2·1.25}), drift −2 N m/s · 0.5 s capped at 0.5 N m on joint 2, the
    # intermittent bias on ((1.5 − 1) mod 0.5 = 0 < 0.1) with its own default rate 1 1/s
    w_loe, w_py, w_int = -math.expm1(-4.0), -math.expm1(-2.0 * 1.25), -math.expm1(-0.5)
    expected = tau + [-0.2 * w_loe * 10.0, 3.0] + w_py * 0.1 * tau + [1.5 * w_int, -0.5]
    np.testing.assert_allclose(model.apply(1.5, q, v, tau), expected, rtol=1e-12)
    applied = model.apply(4.2, q, v, tau)  # hard-over on joint1 (later than the lock), float
    np.testing.assert_allclose(applied, [-limits[0], 0.0], rtol=1e-12)
    q_m, v_m = model.measure(0.15, q, v, lambda a, b: a + b, lambda a, b: b - a, sample=True)
    rng = np.random.default_rng(7)
    n_q, n_v = rng.normal(0.0, 1.0, 2) * 1e-3, rng.normal(0.0, 1.0, 2) * 2e-3
    np.testing.assert_allclose(q_m, [0.01, 0.0] + n_q, rtol=1e-12)
    np.testing.assert_allclose(v_m, [0.02, 0.0] + n_v, rtol=1e-12)


@pytest.mark.parametrize("kind", ["drift", "lock_in_place", "float", "hard_over", "frozen",
                                  "sensor_bias", "sensor_noise"])  # fmt: skip
def test_abrupt_kinds_take_no_rate_as_documented(kind: str) -> None:
    assert "the other kinds are abrupt and take no `rate`" in FAULTS["rate"][1]
    from pinftc.errors import ScenarioError

    with pytest.raises(ScenarioError, match=r"rate is not a known key"):
        parse_scenario({"robot": {"name": "two_link"}, "faults": [{"kind": kind, "rate": 2.0}]})
