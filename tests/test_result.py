"""Result arrays, metrics and the .npz + .json round trip (issue 2, part 7)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import pinftc
from pinftc.errors import OutputError, PinftcError, UnknownNameError
from pinftc.result import Result


def strict_json(text):
    """json.loads refusing NaN and Infinity (not JSON)."""

    def refuse(token):
        raise ValueError(f"non-JSON constant {token}")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def short_result():
    scenario = dataclasses.replace(
        pinftc.paper_scenario(duration=0.6),
        faults=(pinftc.faults.LossOfEffectiveness(kappa=0.3, onset=0.3, rate=1.0),),
        saturation="urdf",
    )
    return pinftc.simulate(scenario, "aftsmc", gains=pinftc.AFTSMCGains.tuned())


def test_result_shapes(short_result):
    r = short_result
    n = len(r)
    assert n == 1201
    for name in ("q", "v", "a", "q_ref", "v_ref", "a_ref", "tau", "tau_applied", "e1", "e2"):
        assert getattr(r, name).shape == (n, 2), name
    assert r.saturated.dtype == bool and r.saturated.shape == (n, 2)
    assert r.controller_state.shape == (n, 3)
    assert r.u_sw.shape == (n, 2) and r.rho_hat.shape == (n,)
    assert set(r.internals) == {"sigma", "s"}
    assert r.joint_names == ("joint1", "joint2")
    assert r.controller["name"] == "aftsmc"
    assert r.fault_onset == 0.3
    with pytest.raises(UnknownNameError, match="rho_hat, u_sw"):
        r.state("w")


def test_measurements_without_sensor_faults_are_read_only_views_of_the_state(short_result):
    r = short_result
    for measured, state in ((r.q_measured, r.q), (r.v_measured, r.v)):
        assert np.shares_memory(measured, state) and measured.shape == state.shape
        np.testing.assert_array_equal(measured, state)
        with pytest.raises(ValueError, match="read-only"):
            measured[0, 0] = 1.0
    assert r.q.flags.writeable  # the state itself stays the caller's to edit


def test_save_load_round_trip(short_result, tmp_path):
    r = short_result
    npz, meta = r.save(tmp_path / "run")
    assert npz == tmp_path / "run.npz" and meta == tmp_path / "run.json"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json", "run.npz"]  # no temp files
    loaded = Result.load(tmp_path / "run.npz")
    for name, arr in r.arrays().items():
        np.testing.assert_array_equal(getattr_array(loaded, name), arr, err_msg=name)
        assert getattr_array(loaded, name).dtype == arr.dtype
    assert loaded.joint_names == r.joint_names
    assert loaded.state_layout == r.state_layout
    assert loaded.controller == r.controller
    assert loaded.fault_onset == r.fault_onset
    assert loaded.status == r.status
    np.testing.assert_array_equal(loaded.rho_hat, r.rho_hat)
    assert loaded.metrics().to_dict() == r.metrics().to_dict()


def getattr_array(result, name):
    if name.startswith("internal_"):
        return result.internals[name[len("internal_") :]]
    return getattr(result, name)


def test_json_is_valid_and_carries_metrics_and_scenario(short_result, tmp_path):
    _, meta = short_result.save(tmp_path / "run.json")
    data = strict_json(meta.read_text())
    assert data["metrics"] == json.loads(json.dumps(short_result.metrics().to_dict()))
    assert data["metrics"]["definitions"]["convergence_time_e1"].startswith("earliest t")
    scenario = data["scenario"]
    assert scenario["robot"]["name"] == "two_link"
    assert scenario["nominal"]["inertia_scale"] == pytest.approx(0.98)
    assert scenario["integrator"] == "bs3" and scenario["step"] == 5e-4
    assert scenario["faults"][0]["kind"] == "loss_of_effectiveness"
    assert scenario["saturation"] == [1500.0, 500.0]


def test_json_has_no_nan_even_when_metrics_are_undefined(tmp_path):
    """A run too short to converge has NaN metrics: they must be written as null."""
    r = pinftc.simulate(pinftc.paper_scenario(duration=0.01), "aftsmc")
    assert math.isnan(r.metrics()["convergence_time_e1"])
    _, meta = r.save(tmp_path / "short")
    data = strict_json(meta.read_text())
    assert data["metrics"]["values"]["convergence_time_e1"] is None
    assert data["fault_onset"] == 5.0


def test_abrupt_fault_and_no_fault_results_save_as_valid_json(tmp_path):
    """ι = inf (abrupt fault, S3) and T_end = inf (no fault) are not JSON numbers."""
    base = pinftc.paper_scenario(duration=0.05)
    abrupt = dataclasses.replace(
        base, faults=(pinftc.faults.LossOfEffectiveness(kappa=0.3, onset=0.02, rate=math.inf),)
    )
    r = pinftc.simulate(abrupt, "ctc")
    _, meta = r.save(tmp_path / "abrupt")
    data = strict_json(meta.read_text())
    assert data["scenario"]["faults"][0]["rate"] == "inf"
    loaded = Result.load(tmp_path / "abrupt")
    np.testing.assert_array_equal(loaded.tau_applied, r.tau_applied)
    none = pinftc.simulate(dataclasses.replace(base, faults=()), "ctc")
    _, meta = none.save(tmp_path / "none")
    assert strict_json(meta.read_text())["fault_onset"] is None
    assert Result.load(tmp_path / "none").fault_onset == math.inf


def test_save_overwrites_atomically(short_result, tmp_path):
    short_result.save(tmp_path / "run")
    first = (tmp_path / "run.npz").read_bytes()
    short_result.save(tmp_path / "run")
    assert (tmp_path / "run.npz").read_bytes() == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.json", "run.npz"]


def test_save_to_an_unwritable_place_is_an_output_error(short_result, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError, match="cannot write"):
        short_result.save(blocker / "run")


def test_loading_a_missing_result_is_a_typed_error(tmp_path):
    with pytest.raises(PinftcError, match="nothing"):
        Result.load(tmp_path / "nothing")


def test_diverged_result_round_trips(tmp_path):
    base = pinftc.paper_scenario(duration=0.5)
    r = pinftc.simulate(
        dataclasses.replace(base, velocity_bound=2.0), "ctc", raise_on_divergence=False
    )
    assert r.status == "diverged"
    r.save(tmp_path / "diverged")
    loaded = Result.load(tmp_path / "diverged")
    assert loaded.status == "diverged"
    assert loaded.message == r.message
    np.testing.assert_array_equal(loaded.t, r.t)


def test_loading_something_else_is_a_typed_error(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(PinftcError, match="junk.npz"):
        Result.load(tmp_path / "junk.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(PinftcError, match="missing"):
        Result.load(tmp_path / "other")


def test_every_scenario_feature_describes_itself_as_valid_json(two_link):
    """Scenario.to_dict (written beside every result) must stay JSON with every option set."""
    scenario = pinftc.Scenario(
        robot=two_link,
        nominal=two_link.scaled(0.9),
        reference=pinftc.references.MinimumJerkReference(
            start=[0.0, 0.0], goal=[1.0, -1.0], duration=0.5
        ),
        q0=[0.0, 0.0],
        v0=[0.0, 0.0],
        duration=0.01,
        step=1e-3,
        integrator="euler",
        faults=(
            pinftc.faults.Bias(bias=lambda t: [t, t], onset=0.0, rate=math.inf),
            pinftc.faults.CustomFault(function=lambda t, q, v, tau: 0 * tau, label="none"),
        ),
        disturbance=pinftc.disturbances.CallableDisturbance(lambda t, q, v: 0 * v, label="zero"),
        friction=pinftc.disturbances.Friction(viscous=[0.1, 0.1], coulomb=[0.0, 0.0]),
        mode=pinftc.SampledMode(period=2e-3, velocity_noise=1e-4, seed=5),
        saturation=[1e3, 1e3],
        name="everything",
    )
    text = json.dumps(scenario.to_dict(), allow_nan=False)
    data = strict_json(text)
    assert data["mode"]["kind"] == "sampled" and data["mode"]["seed"] == 5
    assert data["faults"][0]["rate"] == "inf"
    assert data["reference"]["kind"] == "min_jerk"
    r = pinftc.simulate(scenario, "ctc")
    assert r.scenario == data


def test_names_with_dots_are_kept(short_result, tmp_path):
    npz, meta = short_result.save(tmp_path / "kappa0.3")
    assert (npz.name, meta.name) == ("kappa0.3.npz", "kappa0.3.json")
    for given in ("kappa0.3", "kappa0.3.npz", "kappa0.3.json"):
        np.testing.assert_array_equal(Result.load(tmp_path / given).t, short_result.t)


def test_saved_files_get_the_usual_permissions(short_result, tmp_path):
    import os
    import stat

    mask = os.umask(0)
    os.umask(mask)
    npz, meta = short_result.save(tmp_path / "run")
    for path in (npz, meta):
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask  # not mkstemp's 0600


def test_repr_summarises_instead_of_dumping_arrays():
    import pinftc

    result = pinftc.simulate(pinftc.paper_scenario(duration=0.05), "ctc")
    text = repr(result)
    assert "'ctc'" in text and "101 samples" in text and "joint1" in text
    assert len(text) < 300
