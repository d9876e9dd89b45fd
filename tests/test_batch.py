"""The numba kernels on a leading batch axis (..., n), against direct NumPy formulas.

Independent truth: S5–S12 written out in array form in tests/_truths.py (φ from its
singular textbook form sign(e)|e|^{1−λ} tanh(k|e|^λ), φ' from (S6)), the reference, fault,
disturbance and friction objects of pinftc evaluated row by row, and the Runge–Kutta stage sum
x + h Σ a_ij D_j computed with NumPy. Every batch row must match its own direct value, so
rows cannot leak into each other. The stage kernels take one parameter row per run (gains,
reference, limits, faults, disturbance, friction, bound) and a ``members`` map from batch
positions to those rows; the fixtures give every run different parameters and permute the
map, so a position reading another run's row shows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _truths import direct_command, direct_zdot, random_aftsmc_gains

from pinftc import _kernels, engine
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
    """B different closed-loop stages on an n-joint arm, each run with its own parameters.

    Positions p = 0..B-1 hold the states; ``members[p]`` is the run whose parameter row
    they use (a permutation, plus one parameter row no position uses).
    """

    def __init__(self, rng, n=4, batch=3, law=_kernels.LAW_AFTSMC):
        self.n, self.batch, self.law = n, batch, law
        self.nz = n + 1 if law == _kernels.LAW_AFTSMC else 0
        self.nx = 2 * self.n + self.nz
        runs = batch + 1
        self.members = rng.permutation(runs)[:batch].astype(np.int64)
        self.g = [random_aftsmc_gains(rng, n, lam_low=0.5) for _ in range(runs)]
        if law == _kernels.LAW_AFTSMC:
            self.law_rows = np.array(
                [
                    _kernels.aftsmc_law_rows(
                        gain_matrix(g), g["epsilon"], 1 / g["iota_a"], g["leakage"]
                    )
                    for g in self.g
                ]
            )
        else:
            self.kp, self.kd = rng.uniform(1, 100, (runs, n)), rng.uniform(1, 20, (runs, n))
            self.law_rows = np.stack((self.kp, self.kd), axis=1)
        self.params = np.zeros((runs, len(_kernels.PARAM_ROWS), n))
        self.params[:, : self.law_rows.shape[1]] = self.law_rows
        self.tableau = INTEGRATORS["bs3"]
        self.h = 5e-3
        self.x = rng.uniform(-1, 1, (batch, self.nx))
        if self.nz:
            self.x[:, -1] = np.abs(self.x[:, -1])
        self.derivs = rng.uniform(-3, 3, (self.tableau.stages, batch, self.nx))
        self.ws = np.zeros((batch, self.nx + len(_kernels.WS_BLOCKS) * n))
        self.io = np.full((6, batch, n), np.nan)
        self.noise = np.zeros((runs, 1, 2, n))  # no sensor noise (S24)
        n_int = 2 if law == _kernels.LAW_AFTSMC else 0
        self.log = np.full(
            (2, batch, 1 + len(_kernels.LOG_BLOCKS) * n + self.nz + n_int * n), np.nan
        )

    def shared(self):
        """The kernels' (groups, table) for the current parameter rows (as run_lockstep)."""
        groups = engine._time_function_groups(self.params)
        return groups, np.full((self.params.shape[0], 4, self.n), np.nan)

    def block(self, name):
        start = self.nx + _kernels.WS_BLOCKS.index(name) * self.n
        return self.ws[:, start : start + self.n]

    def set_row(self, run, name, value):
        """Row ``name`` of ``run``'s parameter matrix (:data:`_kernels.PARAM_ROWS`)."""
        self.params[run, _kernels.PARAM_ROWS.index(name)] = value


def random_reference(rng, kind, n):
    if kind == "sinusoid":
        ref = SinusoidalReference(
            amplitude=rng.uniform(0.1, 1, n),
            frequency=rng.uniform(0.5, 3, n),
            phase=rng.uniform(-1, 1, n),
            offset=rng.uniform(-1, 1, n),
        )
        return ref, _kernels.REF_SINUSOID, [ref.amplitude, ref.frequency, ref.phase, ref.offset]
    duration, t_start = rng.uniform(0.5, 1.5), rng.uniform(0.0, 0.5)
    ref = MinimumJerkReference(
        start=rng.uniform(-1, 1, n), goal=rng.uniform(-1, 1, n), duration=duration,
        t_start=t_start,
    )  # fmt: skip
    rows = [ref.start, ref.goal, np.full(n, duration), np.full(n, t_start)]
    return ref, _kernels.REF_MINIMUM_JERK, rows


@pytest.mark.parametrize("law", [_kernels.LAW_AFTSMC, _kernels.LAW_CTC])
def test_stage_command_rows(rng, law):
    f = StageFixture(rng, law=law)
    n, stage, t = f.n, 2, 0.7
    runs = f.law_rows.shape[0]
    refs = []
    drawn = [random_reference(rng, ("sinusoid", "min_jerk")[b % 2], n) for b in range(runs - 1)]
    drawn.append(drawn[-1])  # both reference kinds in one batch, the last two runs share one
    for b, (ref, kind, rows) in enumerate(drawn):
        refs.append(ref)
        f.set_row(b, "ref_kind", kind)
        for i, row in enumerate(rows):
            f.set_row(b, f"ref{i}", row)
    a_row = np.ascontiguousarray(f.tableau.a[stage])
    groups, table = f.shared()
    assert groups[0, runs - 1] == runs - 2 and list(groups[0, : runs - 1]) == list(range(runs - 1))
    _kernels.stage_command(
        stage,
        t,
        f.h,
        f.x,
        f.derivs,
        a_row,
        f.ws,
        f.io,
        f.members,
        law,
        f.params,
        groups,
        table,
        f.noise,
        0,
    )
    xs = f.x + f.h * np.einsum("j,jbc->bc", a_row[:stage], f.derivs[:stage])
    np.testing.assert_allclose(f.ws[:, : f.nx], xs, rtol=1e-14, atol=1e-14)
    for p, b in enumerate(f.members):
        qd, vd, ad = refs[b](t)
        for name, want in (("qd", qd), ("vd", vd), ("ad", ad)):
            np.testing.assert_allclose(f.block(name)[p], want, rtol=1e-13, atol=1e-13)
        e1, e2 = xs[p, :n] - qd, xs[p, n : 2 * n] - vd
        np.testing.assert_allclose(f.block("e1")[p], e1, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(f.block("e2")[p], e2, rtol=1e-13, atol=1e-13)
        if law == _kernels.LAW_AFTSMC:
            a_cmd, w, sigma = direct_command(f.g[b], e1, e2, ad, xs[p, 2 * n : 3 * n])
            np.testing.assert_allclose(f.block("w")[p], w, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(f.block("sigma")[p], sigma, rtol=1e-12, atol=1e-12)
        else:
            a_cmd = ad - f.kd[b] * e2 - f.kp[b] * e1  # (S21)
        np.testing.assert_allclose(f.block("a_cmd")[p], a_cmd, rtol=1e-12, atol=1e-12)
    # Pinocchio's inputs: the stage q, q̇ and the command, one (n,) row per position.
    np.testing.assert_array_equal(f.io[0], f.ws[:, :n])
    np.testing.assert_array_equal(f.io[1], f.ws[:, n : 2 * n])
    np.testing.assert_array_equal(f.io[2], f.block("a_cmd"))


def test_phased_law_equals_the_array_kernel_bit_for_bit(rng):
    """The stage kernel's law in phases over the joints is _aftsmc_joint's arithmetic.

    With η = 0.5 on some joints (the √ path) and other η on the rest; independent truth:
    the NumPy form of (S5)-(S9) with np.power.
    """
    f = StageFixture(rng, n=7, batch=5)
    for b, g in enumerate(f.g):
        g["eta"][::2] = 0.5
        f.params[b, : f.law_rows.shape[1]] = _kernels.aftsmc_law_rows(
            gain_matrix(g), g["epsilon"], 1 / g["iota_a"], g["leakage"]
        )
    f.x[0, 1] = f.params[f.members[0], _kernels.PARAM_ROWS.index("ref3"), 1]  # e1 = 0 there
    groups, table = f.shared()
    _kernels.stage_command(
        0, 0.3, f.h, f.x, f.derivs, np.zeros(3), f.ws, f.io, f.members, f.law, f.params,
        groups, table, f.noise, 0,
    )  # fmt: skip
    n = f.n
    for p, b in enumerate(f.members):
        e1, e2, ad = f.block("e1")[p], f.block("e2")[p], f.block("ad")[p]
        z = f.x[p : p + 1, 2 * n :]
        out = np.full((3, 1, n), np.nan)
        _kernels.aftsmc_command(e1[None], e2[None], ad[None], z, gain_matrix(f.g[b]), out)
        for name, got in zip(("a_cmd", "w", "sigma"), out[:, 0], strict=True):
            np.testing.assert_array_equal(f.block(name)[p], got)
        expected = direct_command(f.g[b], e1, e2, ad, z[0, :n])
        for name, want in zip(("a_cmd", "w", "sigma"), expected, strict=True):
            np.testing.assert_allclose(f.block(name)[p], want, rtol=1e-12, atol=1e-12)
    assert f.block("e1")[0, 1] == 0.0


def test_eta_one_half_is_the_correctly_rounded_square_root():
    """sig^0.5 is sign·√|x| (IEEE: correctly rounded), within 1 ulp of libm's pow."""
    rng = np.random.default_rng(3)
    at = np.concatenate(
        (rng.uniform(-math.pi / 2, math.pi / 2, 10**5), 10.0 ** rng.uniform(-300, 0, 1000))
    )
    terms = np.array([_kernels._manifold_terms(0.0, 0.0, a, 0.0, 0.0, 1.0, 0.5) for a in at])
    np.testing.assert_array_equal(terms, np.sign(at) * np.sqrt(np.abs(at)))
    power = np.array([math.copysign(abs(a) ** 0.5, a) for a in at])  # CPython: libm pow
    np.testing.assert_array_max_ulp(terms, power, maxulp=1)
    other = np.array([_kernels._manifold_terms(0.0, 0.0, a, 0.0, 0.0, 1.0, 0.7) for a in at[:99]])
    np.testing.assert_array_equal(other, [math.copysign(abs(a) ** 0.7, a) for a in at[:99]])


def test_stage_zero_copies_the_state(rng):
    f = StageFixture(rng)
    f.derivs[:] = np.nan  # stage 0 must not read any derivative
    f.set_row(slice(None), "ref0", 1.0)
    f.set_row(slice(None), "ref1", 1.0)
    _kernels.stage_command(
        0, 0.0, f.h, f.x, f.derivs, np.zeros(3), f.ws, f.io, f.members, f.law, f.params,
        *f.shared(), f.noise, 0,
    )  # fmt: skip
    np.testing.assert_array_equal(f.ws[:, : f.nx], f.x)


def test_plant_input_rows_match_the_fault_and_disturbance_objects(rng, two_link):
    """Runs with different faults (counts too), limits, disturbances and friction, or none."""
    n, batch, t = 2, 4, 6.3
    f = StageFixture(rng, n=n, batch=batch)
    f.ws[:, : f.nx] = f.x
    tau = rng.uniform(-40, 40, (batch, n))
    runs = f.law_rows.shape[0]
    fault_sets = [
        (
            LossOfEffectiveness(kappa=[0.3, 0.6], onset=5.0, rate=1.0),
            LossOfEffectiveness(kappa=0.2, onset=6.0, rate=math.inf, joints=["joint2"]),
            Bias(bias=[1.5, -2.0], onset=1.0, rate=2.0),
            Bias(bias=3.0, onset=7.0, rate=1.0),  # not yet active at t
        ),
        (),
        (Bias(bias=[-4.0, 2.5], onset=6.0, rate=math.inf),),
        (LossOfEffectiveness(kappa=[0.9, 0.1], onset=2.0, rate=3.0, joints=["joint1"]),),
        (LossOfEffectiveness(kappa=0.5, onset=0.0, rate=0.5),),
    ][:runs]
    limits_per_run = [np.array([25.0, np.inf]), None, np.array([5.0, 3.0]), None, None][:runs]
    dists = [
        SinusoidalDisturbance(amplitude=[2.0, 4.0], frequency=[math.pi, 2.0], phase=[0.1, 0.0]),
        None,
        SinusoidalDisturbance(amplitude=[-1.0, 0.5], frequency=[1.0, 7.0], phase=[0.0, 2.0]),
        None,
        None,
    ][:runs]
    frictions = [
        Friction(viscous=[0.5, 0.2], coulomb=[0.3, 0.1], smoothing_velocity=0.05),
        Friction(viscous=[1.5, 0.0], coulomb=[0.0, 2.0], smoothing_velocity=0.2),
        None,
        None,
        None,
    ][:runs]
    first_fault = len(_kernels.PARAM_ROWS)
    n_faults = max(len(x) for x in fault_sets)
    params = np.zeros((runs, first_fault + _kernels.FAULT_ROWS * n_faults, n))
    params[:, first_fault + 1 :: _kernels.FAULT_ROWS] = np.inf  # padding never starts
    f.params = params
    models = []
    for b in range(runs):
        faults = fault_sets[b]
        model = FaultModel.build(two_link, faults)
        models.append(model)
        for i, x in enumerate(faults):
            value = x.kappa if isinstance(x, LossOfEffectiveness) else x.bias
            r = first_fault + _kernels.FAULT_ROWS * i
            params[b, r] = 0.0 if isinstance(x, LossOfEffectiveness) else 1.0
            params[b, r + 1], params[b, r + 2] = x.onset, x.rate
            params[b, r + 3], params[b, r + 4] = model.masks[i], value
        if limits_per_run[b] is not None:
            f.set_row(b, "saturated", 1.0)
            f.set_row(b, "limit", limits_per_run[b])
        if dists[b] is not None:
            f.set_row(b, "disturbed", 1.0)
            f.set_row(b, "dist_amplitude", dists[b].amplitude)
            f.set_row(b, "dist_frequency", dists[b].frequency)
            f.set_row(b, "dist_phase", dists[b].phase)
        if frictions[b] is not None:
            fr = frictions[b]
            f.set_row(b, "rubbing", 1.0)
            f.set_row(b, "viscous", fr.viscous)
            f.set_row(b, "coulomb", fr.coulomb)
            f.set_row(b, "smoothing", fr.smoothing_velocity)
    _kernels.plant_input(t, tau, f.ws, f.io, f.members, f.params, *f.shared(), True)
    for p, b in enumerate(f.members):
        q, v = f.x[p, :n], f.x[p, n : 2 * n]
        lim = limits_per_run[b]
        clipped = np.clip(tau[p], -lim, lim) if lim is not None else tau[p]
        applied = models[b].apply(t, q, v, clipped)  # (S2), (S3)
        total = applied.copy()  # (S1)
        if dists[b] is not None:
            total = total + dists[b](t, q, v)
        if frictions[b] is not None:
            total = total - frictions[b](v)
        np.testing.assert_array_equal(f.block("tau")[p], tau[p])
        np.testing.assert_allclose(f.block("tau_a")[p], applied, rtol=1e-14, atol=1e-13)
        np.testing.assert_allclose(f.block("total")[p], total, rtol=1e-14, atol=1e-13)
        np.testing.assert_array_equal(f.io[2, p], f.block("total")[p])
        np.testing.assert_array_equal(f.block("sat")[p], (clipped != tau[p]).astype(float))
    assert f.block("sat").any()


def test_stage_derivative_rows_and_log(rng):
    f = StageFixture(rng)
    n, nz, stage, t = f.n, f.nz, 1, 0.25
    f.ws[:] = rng.uniform(-1, 1, f.ws.shape)
    f.ws[:, 3 * n] = np.abs(f.ws[:, 3 * n])  # ρ̂ >= 0
    acc = rng.uniform(-5, 5, (f.batch, n))
    _kernels.stage_derivative(stage, acc, f.ws, f.derivs, f.members, f.law, f.params, f.log, 1, t)
    for p, b in enumerate(f.members):
        zdot, s = direct_zdot(
            f.g[b], acc[p] - f.block("ad")[p], f.block("w")[p], f.ws[p, 3 * n : 3 * n + 1]
        )
        expected = np.concatenate((f.ws[p, n : 2 * n], acc[p], zdot))
        np.testing.assert_allclose(f.derivs[stage, p], expected, rtol=1e-13, atol=1e-13)
        row = f.log[1, p]
        assert row[0] == t
        columns = [f.ws[p, :n], f.ws[p, n : 2 * n], acc[p]]
        columns += [f.block(x)[p] for x in ("qd", "vd", "ad", "tau", "tau_a", "sat", "e1", "e2")]
        columns += [f.ws[p, 2 * n : 2 * n + nz], f.block("sigma")[p], s]
        np.testing.assert_allclose(row[1:], np.concatenate(columns), rtol=1e-14, atol=1e-14)
    assert np.isnan(f.log[0]).all()  # row −1 writes nothing, other rows untouched


def test_step_update_and_bounds_per_run(rng):
    f = StageFixture(rng, batch=4)
    n = f.n
    bounds = rng.uniform(40.0, 60.0, f.law_rows.shape[0])
    b_row = np.ascontiguousarray(f.tableau.b)
    f.derivs[:, 2, n + 1] = 1e6  # position 2: |q̇| over the bound
    f.derivs[:, 3, -1] = np.nan  # position 3: ρ̂ not finite
    # Position 1: q̇_1 = 20 rad/s, over its own run's bound 10, under every other run's.
    f.derivs[:, 1, n] = 0.0
    f.x[1, n] = 20.0
    bounds[f.members[1]] = 10.0
    for b, bound in enumerate(bounds):
        f.set_row(b, "bound", bound)
    expected = f.x + f.h * np.einsum("j,jbc->bc", b_row, f.derivs)
    count = _kernels.step_update(f.h, f.x, f.derivs, b_row, f.members, f.params)
    np.testing.assert_allclose(f.x, expected, rtol=1e-14, atol=1e-14)
    assert count == 3
    bad = _kernels.out_of_bounds(f.x, n, bounds[f.members])
    np.testing.assert_array_equal(bad, [False, True, True, True])
