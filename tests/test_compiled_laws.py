"""Every built-in law on the compiled engine (issue 19): SMC (S22), Ref. [25] (S14–S16) and
Ref. [27] (S17–S20) beside the AFTSMC and computed torque.

The truth is the generic path's results stored *before* the compiled laws existed
(``tests/data/generic_path_results.npz``, made by ``tests/data/make_generic_path_results.py``
on the commit it names): both paths must give those numbers bit for bit (one scalar core
per law, shared by the stage kernels and the controller classes).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc import _kernels, simulator
from pinftc.controllers import (
    AFTSMC,
    BoundaryLayerSMC,
    ComputedTorque,
    FixedTimeSuperTwisting,
    NFTSMFixedTime,
)

DATA = Path(__file__).parent / "data"
sys.path.insert(0, str(DATA))
import make_generic_path_results as stored  # noqa: E402

STORED = np.load(DATA / "generic_path_results.npz")
CASES = stored.cases()
FIELDS = ("t", "q", "v", "tau", "tau_applied", "controller_state")


def _check_against_store(key: str, result: pinftc.Result) -> None:
    n = result.t.size
    keep = np.unique(np.r_[np.arange(0, n, stored.EVERY), n - 1])
    for field in FIELDS:
        np.testing.assert_array_equal(
            np.asarray(getattr(result, field))[keep], STORED[f"{key}/{field}"], err_msg=field
        )


def test_the_store_predates_the_compiled_laws() -> None:
    """The store names the commit it was made on: one before the compiled laws."""
    import subprocess

    commit = str(STORED["commit"])
    before = subprocess.run(
        ["git", "merge-base", "--is-ancestor", commit, "HEAD"], cwd=DATA, capture_output=True
    )
    law = subprocess.run(
        ["git", "log", "-1", "--format=%H", "-S", "LAW_REF27 = 4", "--", "pinftc/_kernels.py"],
        cwd=DATA,
        capture_output=True,
        text=True,
    ).stdout.strip()
    if before.returncode == 0 and law:  # a git checkout: the store is older than the laws
        ancestor = subprocess.run(
            ["git", "merge-base", "--is-ancestor", commit, law], cwd=DATA, capture_output=True
        )
        assert ancestor.returncode == 0 and commit != law
    assert sorted({k.split("/")[0] for k in STORED.files if "/" in k}) == sorted(CASES)


@pytest.mark.parametrize("key", sorted(CASES))
def test_compiled_runs_equal_the_stored_generic_path(key: str, monkeypatch) -> None:
    scenario, controller = CASES[key]
    used = []
    original = simulator.run_lockstep
    monkeypatch.setattr(
        simulator, "run_lockstep", lambda *a, **k: used.append(1) or original(*a, **k)
    )
    result = pinftc.simulate(scenario, controller)
    assert used, f"{key} did not take the compiled engine"
    assert result.status == "completed"
    _check_against_store(key, result)


@pytest.mark.parametrize(
    "key", ["two_link-bias-smc", "two_link-loe-ref25", "panda-loe-ref27", "two_link-loe-ctc"]
)
def test_the_generic_path_keeps_its_numbers(key: str) -> None:
    """The classes now evaluate through the kernels' scalar cores: still the stored numbers."""
    scenario, controller = CASES[key]
    _check_against_store(key, pinftc.simulate(scenario, controller, compiled=False))


@pytest.mark.parametrize(
    ("cls", "code"),
    [
        (AFTSMC, _kernels.LAW_AFTSMC),
        (ComputedTorque, _kernels.LAW_CTC),
        (BoundaryLayerSMC, _kernels.LAW_SMC),
        (NFTSMFixedTime, _kernels.LAW_REF25),
        (FixedTimeSuperTwisting, _kernels.LAW_REF27),
    ],
)
def test_each_law_lowers_itself_and_a_subclass_does_not(cls, code, two_link) -> None:
    law = cls(two_link).lower()
    assert not isinstance(law, str)
    assert law[0] == code
    assert law[1].shape[1] == two_link.nv and law[1].shape[0] <= _kernels.LAW_ROWS

    class Mine(cls):  # type: ignore[misc, valid-type]
        def torque(self, *args):
            return super().torque(*args)

    reason = Mine(two_link).lower()
    assert isinstance(reason, str) and "subclasses" in reason and cls.__name__ in reason
    assert not pinftc.batch_compatible(pinftc.paper_scenario(duration=0.1), Mine(two_link))


def test_the_lowered_laws_equal_the_formulas_written_out(two_link, rng) -> None:
    """The scalar cores against NumPy transcriptions of (S14)–(S22), here, not the classes'."""

    def sig(x, p):
        return np.sign(x) * np.abs(x) ** p

    e1, e2, ad = rng.normal(size=(3, 2)) * [[0.5], [2.0], [3.0]]
    z = rng.normal(size=2)
    out = np.empty((3, 2))
    g = pinftc.controllers.BoundaryLayerSMCGains(lam=7.0, k=30.0, phi=0.2)
    _kernels.static_law_command(
        _kernels.LAW_SMC, e1, e2, ad, z, BoundaryLayerSMC(two_link, g).lower()[1], out
    )
    s = e2 + 7.0 * e1
    np.testing.assert_allclose(out[0], ad - 7.0 * e2 - 30.0 * np.clip(s / 0.2, -1, 1), rtol=1e-14)
    np.testing.assert_allclose(out[2], s, rtol=1e-15)

    g25 = pinftc.controllers.NFTSMFixedTimeGains()
    rows = NFTSMFixedTime(two_link, g25).lower()[1]
    _kernels.static_law_command(_kernels.LAW_REF25, e1, e2, ad, z, rows, out)
    s = e1 + g25.k1 * sig(e1, g25.alpha0) + g25.k2 * sig(e2, g25.lambda0)
    m3 = np.where(np.abs(s) >= 1, 1.0, g25.m0)
    r = g25.lambda1 * sig(s, g25.m1) + g25.lambda2 * sig(s, g25.m2) + g25.lambda3 * sig(s, m3)
    a = (
        ad
        - (1 + g25.k1 * g25.alpha0 * np.abs(e1) ** (g25.alpha0 - 1))
        * sig(e2, 2 - g25.lambda0)
        / (g25.k2 * g25.lambda0)
        - r
    )
    np.testing.assert_allclose(out[2], s, rtol=1e-13)
    np.testing.assert_allclose(out[0], a, rtol=1e-12)
    assert rows[-1].tolist() == [1.0, 1.0]  # the torque-level term −(k5 + k6) sign(s)

    g27 = pinftc.controllers.FixedTimeSuperTwistingGains()
    _kernels.static_law_command(
        _kernels.LAW_REF27, e1, e2, ad, z, FixedTimeSuperTwisting(two_link, g27).lower()[1], out
    )
    big_t = e2 + g27.k1 * sig(e1, g27.alpha0)
    s = e1 + g27.k2 ** (-g27.gamma0) * sig(big_t, 1 / g27.gamma0)
    a = (
        ad
        - g27.k1 * g27.alpha0 * np.abs(e1) ** (g27.alpha0 - 1) * e2
        - g27.gamma0
        * g27.k2**g27.gamma0
        * np.maximum(np.abs(big_t), g27.t_min) ** (1 - 1 / g27.gamma0)
        * e2
        - (g27.k_p * sig(s, 0.5) + z)
        - g27.k_r * np.sign(s)
        - g27.lambda1 * sig(s, g27.m1)
        - g27.lambda2 * sig(s, g27.m2)
    )
    np.testing.assert_allclose(out[1], big_t, rtol=1e-14)
    np.testing.assert_allclose(out[2], s, rtol=1e-13)
    np.testing.assert_allclose(out[0], a, rtol=1e-12)


@pytest.mark.parametrize("controller", ["smc", "ref25", "ref27"])
def test_batches_of_the_new_laws_equal_single_runs(controller) -> None:
    base = pinftc.paper_scenario(duration=0.3)
    scenarios = [
        base,
        dataclasses.replace(base, q0=base.q0 + 0.05, name="offset"),
        dataclasses.replace(base, duration=0.2, name="short"),
    ]
    batch = pinftc.simulate_batch(scenarios, controller)
    for scenario, result in zip(scenarios, batch, strict=True):
        single = pinftc.simulate(scenario, controller)
        for field in FIELDS:
            np.testing.assert_array_equal(getattr(result, field), getattr(single, field))
        for name, values in single.internals.items():
            np.testing.assert_array_equal(result.internals[name], values)


def test_internals_of_the_compiled_laws_equal_the_generic_path() -> None:
    scenario = pinftc.paper_scenario(duration=0.2)
    for controller in ("smc", "ref25", "ref27"):
        fast = pinftc.simulate(scenario, controller)
        slow = pinftc.simulate(scenario, controller, compiled=False)
        assert sorted(fast.internals) == sorted(slow.internals)
        for name in slow.internals:
            np.testing.assert_array_equal(fast.internals[name], slow.internals[name])


WINDUP = np.load(DATA / "generic_windup_results.npz")


@pytest.mark.parametrize("key", sorted(stored.windup_cases()))
def test_anti_windup_compiled_equals_the_stored_generic_path(key: str, monkeypatch) -> None:
    """Conditional integration (S27) on the compiled engine, under heavy clipping."""
    scenario, controller = stored.windup_cases()[key]
    used = []
    original = simulator.run_lockstep
    monkeypatch.setattr(
        simulator, "run_lockstep", lambda *a, **k: used.append(1) or original(*a, **k)
    )
    result = pinftc.simulate(scenario, controller)
    assert used and result.saturated.any()
    n = result.t.size
    keep = np.unique(np.r_[np.arange(0, n, stored.EVERY), n - 1])
    for field in FIELDS:
        np.testing.assert_array_equal(
            np.asarray(getattr(result, field))[keep], WINDUP[f"{key}/{field}"], err_msg=field
        )
