"""The numba kernels on a leading batch axis (..., n), against direct NumPy formulas.

Independent truth: S5–S12 written out in array form in tests/_truths.py (φ from its
singular textbook form sign(e)|e|^{1−λ} tanh(k|e|^λ), φ' from (S6)), the reference, fault,
disturbance and friction objects of pinftc evaluated row by row, and the Runge–Kutta stage sum
x + h Σ a_ij D_j computed with NumPy. Every batch row must match its own direct value, so
rows cannot leak into each other.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _truths import direct_command, direct_zdot, random_aftsmc_gains

from pinftc import _kernels
from pinftc.disturbance import Friction, SinusoidalDisturbance
from pinftc.faults import Bias, FaultModel, LossOfEffectiveness
from pinftc.integrators import INTEGRATORS
from pinftc.reference import MinimumJerkReference, SinusoidalReference

GAIN_ROWS = ("alpha", "beta", "lam", "k", "c1", "c2", "eta")


def gain_matrix(g):
    return np.array([g[name] for name in GAIN_ROWS])


@pytest.mark.parametrize("n", [2, 7])
@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_aftsmc_array_kernels_on_batch_axes(rng, n, batch):
    g = random_aftsmc_gains(rng, n, lam_low=0.5)
    e1, e2, a_d, de2 = (rng.uniform(-2, 2, (*batch, n)) for _ in range(4))
    e1[..., 0] = 0.0  # the nonsingular point e1 = 0 inside a batch
    z = rng.uniform(-1, 1, (*batch, n + 1))
    z[..., -1] = np.abs(z[..., -1])
    out = np.full((3, *batch, n), np.nan)
    _kernels.aftsmc_command(e1, e2, a_d, z, gain_matrix(g), out)
    a_cmd, w, sigma = out
    expected = direct_command(g, e1, e2, a_d, z[..., :n])
    for got, want in zip((a_cmd, w, sigma), expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    zdot = np.full(z.shape, np.nan)
    _kernels.aftsmc_state_derivative(de2, w, z, g["epsilon"], 1.0 / g["iota_a"], g["leakage"], zdot)
    np.testing.assert_allclose(
        zdot, direct_zdot(g, de2, expected[1], z[..., n:])[0], rtol=1e-12, atol=1e-12
    )


def test_aftsmc_array_kernels_accept_strided_views(rng):
    n = 3
    g = random_aftsmc_gains(rng, n, lam_low=0.5)
    big = rng.uniform(-1, 1, (4, 2 * n + 3))
    e1, e2, a_d = big[:, 0:n], big[:, 1 : n + 1], big[::-1, 2 : n + 2]
    z = np.ascontiguousarray(big[:, n : 2 * n + 1])
    out = np.full((3, 4, n), np.nan)
    _kernels.aftsmc_command(e1, e2, a_d, z, gain_matrix(g), out)
    expected = direct_command(g, e1, e2, a_d, z[:, :n])
    a_cmd, w, sigma = out
    for got, want in zip((a_cmd, w, sigma), expected, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


class StageFixture:
    """A batch of B different closed-loop stages on an n-joint arm with nz = n + 1."""

    def __init__(self, rng, n=4, batch=3, law=_kernels.LAW_AFTSMC):
        self.n, self.batch, self.law = n, batch, law
        self.nz = n + 1 if law == _kernels.LAW_AFTSMC else 0
        self.nx = 2 * self.n + self.nz
        self.g = random_aftsmc_gains(rng, n, lam_low=0.5)
        if law == _kernels.LAW_AFTSMC:
            self.law_rows = _kernels.aftsmc_law_rows(
                gain_matrix(self.g), self.g["epsilon"], 1 / self.g["iota_a"], self.g["leakage"]
            )
        else:
            self.kp, self.kd = rng.uniform(1, 100, n), rng.uniform(1, 20, n)
            self.law_rows = np.array([self.kp, self.kd])
        self.tableau = INTEGRATORS["bs3"]
        self.h = 5e-3
        self.x = rng.uniform(-1, 1, (batch, self.nx))
        if self.nz:
            self.x[:, -1] = np.abs(self.x[:, -1])
        self.derivs = rng.uniform(-3, 3, (self.tableau.stages, batch, self.nx))
        self.ws = np.zeros((batch, self.nx + len(_kernels.WS_BLOCKS) * n))
        n_int = 2 if law == _kernels.LAW_AFTSMC else 0
        self.log = np.full(
            (2, batch, 1 + len(_kernels.LOG_BLOCKS) * n + self.nz + n_int * n), np.nan
        )

    def block(self, name):
        start = self.nx + _kernels.WS_BLOCKS.index(name) * self.n
        return self.ws[:, start : start + self.n]


@pytest.mark.parametrize("law", [_kernels.LAW_AFTSMC, _kernels.LAW_CTC])
@pytest.mark.parametrize("reference_kind", ["sinusoid", "min_jerk"])
def test_stage_command_rows(rng, law, reference_kind):
    f = StageFixture(rng, law=law)
    n, stage, t = f.n, 2, 0.7
    if reference_kind == "sinusoid":
        ref = SinusoidalReference(
            amplitude=rng.uniform(0.1, 1, n),
            frequency=rng.uniform(0.5, 3, n),
            phase=rng.uniform(-1, 1, n),
            offset=rng.uniform(-1, 1, n),
        )
        kind, rows = (
            _kernels.REF_SINUSOID,
            np.array([ref.amplitude, ref.frequency, ref.phase, ref.offset]),
        )
    else:
        ref = MinimumJerkReference(
            start=rng.uniform(-1, 1, n), goal=rng.uniform(-1, 1, n), duration=1.3, t_start=0.2
        )
        kind = _kernels.REF_MINIMUM_JERK
        rows = np.array([ref.start, ref.goal, np.full(n, 1.3), np.full(n, 0.2)])
    a_row = np.ascontiguousarray(f.tableau.a[stage])
    _kernels.stage_command(stage, t, f.h, f.x, f.derivs, a_row, f.ws, law, f.law_rows, kind, rows)
    xs = f.x + f.h * np.einsum("j,jbc->bc", a_row[:stage], f.derivs[:stage])
    np.testing.assert_allclose(f.ws[:, : f.nx], xs, rtol=1e-14, atol=1e-14)
    qd, vd, ad = ref(t)
    for name, want in (("qd", qd), ("vd", vd), ("ad", ad)):
        np.testing.assert_allclose(
            f.block(name), np.broadcast_to(want, (f.batch, n)), rtol=1e-13, atol=1e-13
        )
    e1, e2 = xs[:, :n] - qd, xs[:, n : 2 * n] - vd
    np.testing.assert_allclose(f.block("e1"), e1, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(f.block("e2"), e2, rtol=1e-13, atol=1e-13)
    if law == _kernels.LAW_AFTSMC:
        a_cmd, w, sigma = direct_command(f.g, e1, e2, ad, xs[:, 2 * n : 3 * n])
        np.testing.assert_allclose(f.block("w"), w, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f.block("sigma"), sigma, rtol=1e-12, atol=1e-12)
    else:
        a_cmd = ad - f.kd * e2 - f.kp * e1  # (S21)
    np.testing.assert_allclose(f.block("a_cmd"), a_cmd, rtol=1e-12, atol=1e-12)


def test_stage_zero_copies_the_state(rng):
    f = StageFixture(rng)
    f.derivs[:] = np.nan  # stage 0 must not read any derivative
    rows = np.array([np.ones(f.n), np.ones(f.n), np.zeros(f.n), np.zeros(f.n)])
    _kernels.stage_command(
        0, 0.0, f.h, f.x, f.derivs, np.zeros(3), f.ws, f.law, f.law_rows, 0, rows
    )
    np.testing.assert_array_equal(f.ws[:, : f.nx], f.x)


@pytest.mark.parametrize("saturate", [True, False])
def test_plant_input_rows_match_the_fault_and_disturbance_objects(rng, two_link, saturate):
    n, batch, t = 2, 4, 6.3
    f = StageFixture(rng, n=n, batch=batch)
    f.ws[:, : f.nx] = f.x
    tau = rng.uniform(-40, 40, (batch, n))
    limits = np.array([25.0, np.inf]) if saturate else np.zeros(0)
    faults = (
        LossOfEffectiveness(kappa=[0.3, 0.6], onset=5.0, rate=1.0),
        LossOfEffectiveness(kappa=0.2, onset=6.0, rate=math.inf, joints=["joint2"]),
        Bias(bias=[1.5, -2.0], onset=1.0, rate=2.0),
        Bias(bias=3.0, onset=7.0, rate=1.0),  # not yet active at t
    )
    model = FaultModel.build(two_link, faults)
    fault_times = np.array(
        [[0.0 if isinstance(x, LossOfEffectiveness) else 1.0, x.onset, x.rate] for x in faults]
    )
    values = [
        np.broadcast_to(
            np.asarray(x.kappa if isinstance(x, LossOfEffectiveness) else x.bias, float), (n,)
        )
        for x in faults
    ]
    fault_rows = np.array([[m, v] for m, v in zip(model.masks, values, strict=True)])
    dist = SinusoidalDisturbance(amplitude=[2.0, 4.0], frequency=[math.pi, 2.0], phase=[0.1, 0.0])
    friction = Friction(viscous=[0.5, 0.2], coulomb=[0.3, 0.1], smoothing_velocity=0.05)
    _kernels.plant_input(
        t, tau, f.ws, limits, fault_times, fault_rows,
        np.array([dist.amplitude, dist.frequency, dist.phase]),
        np.array([friction.viscous, friction.coulomb, np.full(n, 0.05)]),
    )  # fmt: skip
    for b in range(batch):
        q, v = f.x[b, :n], f.x[b, n : 2 * n]
        clipped = np.clip(tau[b], -limits, limits) if saturate else tau[b]
        applied = model.apply(t, q, v, clipped)  # (S2), (S3)
        total = applied + dist(t, q, v) - friction(v)  # (S1)
        np.testing.assert_array_equal(f.block("tau")[b], tau[b])
        np.testing.assert_allclose(f.block("tau_a")[b], applied, rtol=1e-14, atol=1e-13)
        np.testing.assert_allclose(f.block("total")[b], total, rtol=1e-14, atol=1e-13)
        np.testing.assert_array_equal(f.block("sat")[b], (clipped != tau[b]).astype(float))
    if saturate:
        assert f.block("sat").any()


def test_stage_derivative_rows_and_log(rng):
    f = StageFixture(rng)
    n, nz, stage, t = f.n, f.nz, 1, 0.25
    f.ws[:] = rng.uniform(-1, 1, f.ws.shape)
    f.ws[:, 3 * n] = np.abs(f.ws[:, 3 * n])  # ρ̂ >= 0
    acc = rng.uniform(-5, 5, (f.batch, n))
    _kernels.stage_derivative(stage, acc, f.ws, f.derivs, f.law, f.law_rows, f.log, 1, t)
    zdot, s = direct_zdot(f.g, acc - f.block("ad"), f.block("w"), f.ws[:, 3 * n : 3 * n + 1])
    expected = np.concatenate((f.ws[:, n : 2 * n], acc, zdot), axis=1)
    np.testing.assert_allclose(f.derivs[stage], expected, rtol=1e-13, atol=1e-13)
    row = f.log[1]
    np.testing.assert_array_equal(row[:, 0], t)
    columns = [f.ws[:, :n], f.ws[:, n : 2 * n], acc]
    columns += [f.block(b) for b in ("qd", "vd", "ad", "tau", "tau_a", "sat", "e1", "e2")]
    columns += [f.ws[:, 2 * n : 2 * n + nz], f.block("sigma"), s]
    np.testing.assert_allclose(row[:, 1:], np.concatenate(columns, axis=1), rtol=1e-14, atol=1e-14)
    assert np.isnan(f.log[0]).all()  # row −1 writes nothing, other rows untouched


def test_step_update_and_bounds_per_row(rng):
    f = StageFixture(rng, batch=4)
    n, bound = f.n, 50.0
    b_row = np.ascontiguousarray(f.tableau.b)
    f.derivs[:, 2, n + 1] = 1e6  # row 2: |q̇| over the bound
    f.derivs[:, 3, -1] = np.nan  # row 3: ρ̂ not finite
    expected = f.x + f.h * np.einsum("j,jbc->bc", b_row, f.derivs)
    bad = _kernels.step_update(f.h, f.x, f.derivs, b_row, n, bound)
    np.testing.assert_allclose(f.x, expected, rtol=1e-14, atol=1e-14)
    assert bad == 2


def test_a_batch_of_states_reproduces_separate_runs(two_link):
    """B initial states stepped together (stage kernels + rneaInParallel/abaInParallel).

    This is the layout a vectorised simulator would use: states (B, nx) row-major for the
    kernels, Pinocchio's batched calls on (nv, B) column-major copies. Each row must follow
    its own ``simulate`` run.
    """
    import dataclasses

    import pinocchio as pin

    import pinftc
    from pinftc.simulator import _ClosedLoop, _StageKernels

    batch = 3
    base = pinftc.paper_scenario(duration=0.2)
    base = dataclasses.replace(
        base, faults=(LossOfEffectiveness(kappa=0.3, onset=0.05, rate=20.0),)
    )
    q0s = np.array([[0.5, 0.5], [0.2, -0.4], [-1.0, 1.2]])
    ctrl = pinftc.AFTSMC(base.nominal)
    k = _StageKernels.lower(_ClosedLoop(base, ctrl))
    n, nz = two_link.nv, ctrl.n_states
    nx = 2 * n + nz
    tab = INTEGRATORS["bs3"]
    h, steps = base.step, int(round(base.duration / base.step))
    x = np.zeros((batch, nx))
    x[:, :n] = q0s
    derivs = np.zeros((tab.stages, batch, nx))
    ws = np.zeros((batch, nx + len(_kernels.WS_BLOCKS) * n))
    log = np.full((steps + 1, batch, 1 + len(_kernels.LOG_BLOCKS) * n + nz + 2 * n), np.nan)
    nominal_pool, plant_pool = (
        pin.ModelPool(base.nominal.model, batch),
        pin.ModelPool(two_link.model, batch),
    )
    q_f, v_f, a_f, tau_f, acc_f = (np.zeros((n, batch), order="F") for _ in range(5))
    a_cmd = slice(
        nx + _kernels.WS_BLOCKS.index("a_cmd") * n, nx + (_kernels.WS_BLOCKS.index("a_cmd") + 1) * n
    )
    total = slice(
        nx + _kernels.WS_BLOCKS.index("total") * n, nx + (_kernels.WS_BLOCKS.index("total") + 1) * n
    )

    def stage(i, t, row):
        a_row = np.ascontiguousarray(tab.a[i])
        _kernels.stage_command(
            i, t, h, x, derivs, a_row, ws, k.law, k.law_rows, k.ref_kind, k.ref_rows
        )
        q_f[:], v_f[:], a_f[:] = ws[:, :n].T, ws[:, n : 2 * n].T, ws[:, a_cmd].T
        pin.rneaInParallel(1, nominal_pool, q_f, v_f, a_f, tau_f)
        _kernels.plant_input(
            t, np.ascontiguousarray(tau_f.T), ws, k.limits, k.fault_times, k.fault_rows,
            k.disturbance_rows, k.friction_rows,
        )  # fmt: skip
        a_f[:] = ws[:, total].T
        pin.abaInParallel(1, plant_pool, q_f, v_f, a_f, acc_f)
        _kernels.stage_derivative(
            i, np.ascontiguousarray(acc_f.T), ws, derivs, k.law, k.law_rows, log, row, t
        )

    for step in range(steps):
        for i in range(tab.stages):
            stage(i, step * h + tab.c[i] * h, step if i == 0 else -1)
        assert _kernels.step_update(h, x, derivs, tab.b, n, 1e4) == 0
    stage(0, steps * h, steps)
    for b in range(batch):
        single = pinftc.simulate(dataclasses.replace(base, q0=q0s[b]))
        np.testing.assert_allclose(log[:, b, 1 : 1 + n], single.q, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(
            log[:, b, 1 + 6 * n : 1 + 7 * n], single.tau, rtol=1e-10, atol=1e-10
        )
        np.testing.assert_allclose(
            log[:, b, 1 + 11 * n : 1 + 11 * n + nz], single.controller_state, rtol=1e-10, atol=1e-12
        )
