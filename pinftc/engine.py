"""The compiled closed-loop engine: runs of one arm advanced in lockstep (continuous mode).

One implementation for one run and for many: :func:`pinftc.simulate` hands it a batch of
one, :func:`pinftc.simulate_batch` a group of runs sharing the plant and nominal models,
integrator and step. Per integrator stage it makes three numba kernel calls
(:mod:`pinftc._kernels`: reference, errors and law; saturation, faults, disturbance and
friction; ż and the log) for the whole batch and two Pinocchio calls between them, the
nominal RNEA (S13, S21) and the plant's ABA (S1): ``pinocchio.rnea``/``aba`` when one run is
left, ``rneaInParallel``/``abaInParallel`` on a ``ModelPool`` otherwise. Both use the same
algorithms with the WORLD convention, so a run gives the same numbers, bit for bit, alone or
in any batch.

Every per-run parameter (gains, reference, saturation limits, faults, disturbance,
friction, velocity bound) is a row of the run's parameter matrix
(:data:`pinftc._kernels.PARAM_ROWS`), stacked over the batch; durations are per run too. A run that
reaches its own duration or diverges is dropped from the batch at that step (its log stops
there, exactly as if it had run alone); the others go on.

State of run b: ``x = [q (nq) | q̇ (n), z (nz)]``, n = nv. Its stage derivative is
``D = [q̇, q̈, ż]`` (2 n + nz), so an explicit Runge–Kutta stage is ``[q ⊕ h Σ a_ij q̇_j |
y + h Σ a_ij D_j]``: ⊕ is ``q + dq`` on revolute and prismatic joints and Pinocchio's SO(2)
integrate on the (cos θ, sin θ) pair of a continuous (revolute unbounded) joint
(:func:`lower_joints`), with Pinocchio's arithmetic, so the numbers are those of the generic
path's ``pinocchio.integrate`` and ``pinocchio.difference``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import pinocchio as pin

from pinftc import _kernels
from pinftc.disturbance import Disturbance, Friction
from pinftc.errors import ParameterError
from pinftc.faults import FaultModel, FrozenSensor, Intermittent, SensorNoise
from pinftc.integrators import ButcherTableau
from pinftc.result import ARRAY_FIELDS, MEASURED_FIELDS

__all__ = [
    "LOG_CHUNK_BYTES",
    "CompiledRun",
    "Outcome",
    "StageKernels",
    "check_state",
    "log_fields",
    "lower_joints",
    "lower_plant",
    "lower_reference",
    "run_lockstep",
]

Array = np.ndarray

LOG_CHUNK_BYTES = 2**20
"""Size of the log buffer the kernels write a batch into before it is copied per run.

Small enough to stay in a core's L2 cache between the kernels' writes and the copy
(measured at B = 64 on the panda: 32 MiB 3.24-3.31 µs per scenario-stage, 1 MiB 3.16)."""

_WORLD = pin.Convention.WORLD  # abaInParallel's convention; pin.aba defaults to LOCAL


_ROW = {name: i for i, name in enumerate(_kernels.PARAM_ROWS)}


@dataclass(frozen=True)
class StageKernels:
    """One run lowered to the compiled stage kernels (_kernels).

    Attributes:
        law: Law code (:data:`~pinftc._kernels.LAWS`).
        params: The run's parameter matrix, (P, n) (:data:`~pinftc._kernels.PARAM_ROWS`).
        noise: Its sensor-noise fault (:class:`~pinftc.faults.SensorNoise`), whose draws
            the engine tables, or None.
    """

    law: int
    params: Array
    noise: Any = None

    @classmethod
    def lower(cls, loop: Any) -> StageKernels | None:
        """The compiled form of a closed loop, or None when some part has none."""
        lowered = cls.lower_or_reason(loop)
        return lowered if isinstance(lowered, StageKernels) else None

    @classmethod
    def lower_or_reason(cls, loop: Any) -> StageKernels | str:
        """The compiled form of a closed loop, or why it has none.

        ``loop`` is the simulator's closed loop (scenario, controller, reference, fault
        model, disturbance, friction, limits, ``euclidean``). Only exact types are lowered
        (here and in the ``lower_*`` helpers): a subclass may override the behaviour the
        kernels reimplement, so it goes through the generic path.
        """
        joints = lower_joints(loop.model)
        if isinstance(joints, str):
            return joints
        if not loop.euclidean and any(
            isinstance(_inner(f), FrozenSensor) for f in loop.fault_model.faults
        ):
            # its held q would need nq entries in the fault's (P, n) rows
            return (
                "a frozen sensor on an arm with continuous joints (nq != nv) has no compiled form"
            )
        reference = loop.reference.lower()
        if isinstance(reference, str):
            return reference
        params = lower_plant(loop.fault_model, loop.disturbance, loop.friction, loop.nv)
        if isinstance(params, str):
            return params
        law = loop.controller.lower()
        if isinstance(law, str):
            return law
        code, law_rows = law
        params[: law_rows.shape[0]] = law_rows
        params[_ROW["ref0"] : _ROW["ref0"] + 4] = reference[1]
        params[_ROW["ref_kind"]] = reference[0]
        params[_ROW["bound"]] = float(loop.scenario.velocity_bound)
        if loop.limits is not None:
            params[_ROW["saturated"]] = 1.0
            params[_ROW["limit"]] = np.asarray(loop.limits, dtype=float)
        noisy = [f for f in loop.fault_model.faults if isinstance(_inner(f), SensorNoise)]
        if len(noisy) > 1:
            return "more than one sensor-noise fault has no compiled form"
        return cls(code, params, _inner(noisy[0]) if noisy else None)


_ONE_DOF = ("RX", "RY", "RZ", "PX", "PY", "PZ", "RevoluteUnaligned", "PrismaticUnaligned")
_UNBOUNDED = ("RUBX", "RUBY", "RUBZ", "RevoluteUnboundedUnaligned")


def lower_joints(model: pin.Model) -> Array | str:
    """The ``unbounded`` parameter row of an arm, (n,): 1 on continuous joints, else 0.

    Revolute and prismatic joints (nq = nv = 1) and revolute unbounded ones (nq = 2:
    (cos θ, sin θ), nv = 1) have compiled forms; joint j's q then starts at j + (continuous
    joints before j), which is checked against the model's ``idx_q``.

    Returns:
        The row, or why the arm has no compiled form (naming the joint and its kind).
    """
    row = np.zeros(model.nv)
    qi = 0
    for j in range(1, model.njoints):
        joint = model.joints[j]
        kind = joint.shortname().removeprefix("JointModel")
        if kind in _UNBOUNDED:
            width = 2
        elif kind in _ONE_DOF:
            width = 1
        else:
            return f"joint kind {kind} (joint {model.names[j]!r}) has no compiled form"
        if joint.nv != 1 or joint.nq != width or joint.idx_q != qi or joint.idx_v != j - 1:
            return f"joint {model.names[j]!r} ({kind}) is not ordered as the kernels expect"
        row[joint.idx_v] = float(width == 2)
        qi += width
    if qi != model.nq:
        return f"the model's nq = {model.nq} is not its joints' {qi}"
    return row


def lower_reference(ref: Any, n: int) -> tuple[int, Array] | None:
    """(reference code, parameter rows) for :func:`_kernels.reference_values`, else None.

    The reference lowers itself (:meth:`pinftc.reference.Reference.lower`).
    """
    lowered = ref.lower() if callable(getattr(ref, "lower", None)) else "no compiled form"
    return None if isinstance(lowered, str) else lowered


def lower_plant(
    fault_model: FaultModel,
    disturbance: Disturbance,
    friction: Friction | None,
    n: int,
    *,
    overriding: bool = True,
) -> Array | str:
    """A parameter matrix (P, n) with the plant's rows filled: faults, disturbance, friction.

    The law, reference, bound and saturation rows are left zero (no saturation). Returns
    why not as a message when some part has no compiled form. ``friction`` is None for
    none (also for zero friction). ``overriding=False`` refuses the overriding fault kinds
    (for :func:`pinftc._kernels.plant_torques`, which keeps no τ(T_k⁻)).
    """
    faults = fault_model.faults
    params = np.zeros((len(_kernels.PARAM_ROWS) + _kernels.FAULT_ROWS * len(faults), n))
    for i, (fault, mask) in enumerate(zip(faults, fault_model.masks, strict=True)):
        rows = fault.lower(mask, fault_model.limits)
        if isinstance(rows, str):
            return f"fault {i} ({rows})"
        if not overriding and rows[0, 0] >= _kernels.FAULT_LOCK:
            return f"fault {i} ({fault.kind}) overrides the command"
        r = len(_kernels.PARAM_ROWS) + _kernels.FAULT_ROWS * i
        params[r : r + _kernels.FAULT_ROWS] = rows
        if rows[0, 0] >= _kernels.FAULT_SENSOR_BIAS:
            params[_ROW["sensed"]] = 1.0
    sinusoid = disturbance.lower(n)
    if isinstance(sinusoid, str):
        return sinusoid
    if sinusoid is not None:
        params[_ROW["disturbed"]] = 1.0
        params[_ROW["dist_amplitude"] : _ROW["dist_amplitude"] + 3] = sinusoid
    if friction is not None:
        rows = friction.lower()
        if isinstance(rows, str):
            return rows
        params[_ROW["rubbing"]] = 1.0
        params[_ROW["viscous"] : _ROW["viscous"] + 3] = rows
    return params


@dataclass(frozen=True)
class CompiledRun:
    """One run for :func:`run_lockstep`.

    Attributes:
        kernels: Its lowered parameters.
        x0: Initial state [q | q̇, z], (2 n + nz,).
        n_steps: Number of integration steps (samples written: n_steps + 1).
    """

    kernels: StageKernels
    x0: Array
    n_steps: int


@dataclass
class Outcome:
    """How one run of a batch ended.

    Attributes:
        count: Samples written.
        failure: (time [s], joint index, reason) when it diverged, else None.
        fields: The Result's arrays (``t``, ``q``, ..., ``internals``).
    """

    count: int
    failure: tuple[float, int, str] | None
    fields: dict[str, Any] = field(repr=False)


def check_state(v: Array, y: Array, bound: float) -> tuple[int, str] | None:
    """None if the state is fine, else (joint index, reason) for the divergence message.

    Args:
        v: q̇ [rad/s].
        y: [q̇, z] (z must be finite too).
        bound: Bound on every |q̇_i| [rad/s].
    """
    if np.abs(v).max() <= bound and math.isfinite(y.sum()):
        return None
    bad_v = ~np.isfinite(v)
    if bad_v.any():
        return int(np.flatnonzero(bad_v)[0]), "non-finite velocity"
    over = np.abs(v) > bound
    if over.any():
        j = int(np.flatnonzero(over)[0])
        return j, f"|q̇| = {abs(v[j]):.4g} rad/s exceeds the bound {bound:g}"
    return 0, "non-finite controller state"


def _stack(runs: Sequence[CompiledRun], n: int) -> Array:
    """The runs' parameter matrices as one (B, P, n) array.

    A run with fewer faults than another pads with faults that never start (T_k = inf).
    """
    size = max(r.kernels.params.shape[0] for r in runs)
    params = np.zeros((len(runs), size, n))
    first_fault = len(_kernels.PARAM_ROWS)
    params[:, first_fault + 1 :: _kernels.FAULT_ROWS] = math.inf  # onset
    params[:, first_fault + 2 :: _kernels.FAULT_ROWS] = 1.0  # rate
    for b, run in enumerate(runs):
        rows = run.kernels.params
        params[b, : rows.shape[0]] = rows
    return params


def _inner(fault: Any) -> Any:
    return fault.inner if isinstance(fault, Intermittent) else fault


def _noise_table(runs: Sequence[CompiledRun], n: int) -> Array:
    """Each run's sensor-noise draws at its samples, (B, S, 2, n) (zeros where none)."""
    noisy = [r.kernels.noise is not None for r in runs]
    samples = max((r.n_steps + 1 for r, on in zip(runs, noisy, strict=True) if on), default=1)
    table = np.zeros((len(runs), samples, 2, n))
    for b, run in enumerate(runs):
        if noisy[b]:
            table[b, : run.n_steps + 1] = run.kernels.noise.draws(run.n_steps + 1, n)
    return table


def _set_numba_threads(threads: int) -> int:
    """Use ``threads`` of numba's threads (at most its pool's size); returns the former count."""
    import numba

    former = int(numba.get_num_threads())
    pool = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    numba.set_num_threads(max(1, min(int(threads), pool)))
    return former


def _time_function_groups(params: Array) -> Array:
    """Each run's reference group (row 0) and disturbance group (row 1), (2, B) integers.

    A group is named by its first run; runs with the same parameter rows share it, so the
    kernels evaluate each reference and disturbance once per stage, not once per run.
    """
    blocks = (
        slice(_ROW["ref0"], _ROW["ref_kind"] + 1),
        slice(_ROW["disturbed"], _ROW["dist_phase"] + 1),
    )
    groups = np.empty((2, params.shape[0]), dtype=np.int64)
    for i, block in enumerate(blocks):
        first: dict[bytes, int] = {}
        for b in range(params.shape[0]):
            groups[i, b] = first.setdefault(params[b, block].tobytes(), b)
    return groups


_PAGE_DOUBLES = 4096 // 8


def _touched(shape: tuple[int, int]) -> Array:
    """An uninitialised array whose memory pages have all been touched once, in order.

    First touches of fresh pages cost more inside the chunk copies than in one pass up
    front (much more on some virtual machines); writing one value per 4 KiB page makes
    that pass without writing the whole array twice. Panda, B = 64, warm memory, per
    scenario-stage: a full NaN fill 3.18-3.21 µs, this 3.14-3.16, no pass 3.12-3.13.
    Only the rows a run reaches are written and kept.
    """
    array = np.empty(shape)
    array.reshape(-1)[::_PAGE_DOUBLES] = np.nan
    return array


def run_lockstep(
    runs: Sequence[CompiledRun],
    plant: pin.Model,
    nominal: pin.Model,
    tableau: ButcherTableau,
    h: float,
    internal_names: tuple[str, ...],
    *,
    threads: int = 1,
    progress: Callable[[float], None] | None = None,
) -> list[Outcome]:
    """Advance runs of one arm in lockstep on the compiled stage kernels.

    Args:
        runs: The runs; one law, one state width (n, nz) for all.
        plant: The plant model all runs share (ABA, S1).
        nominal: The nominal model all runs' controllers share (RNEA, S13/S21).
        tableau: The explicit Runge–Kutta method.
        h: Step [s].
        internal_names: The law's logged internals (each n columns).
        threads: Threads of Pinocchio's parallel calls (when more than one run is left).
        progress: Called with the completed fraction of the longest run.

    Returns:
        One outcome per run, in order.

    Raises:
        ParameterError: the runs do not share one law and one state width.
    """
    if not runs:
        return []
    n, nq = int(plant.nv), int(plant.nq)
    extra = nq - n  # one more q entry per continuous joint
    nx = runs[0].x0.size
    nz = nx - nq - n
    for run in runs:
        if run.kernels.law != runs[0].kernels.law or run.x0.size != nx:
            raise ParameterError("runs", run.kernels.law, "one law and state size for a batch")
    joints = lower_joints(plant)
    if isinstance(joints, str):
        raise ParameterError("plant", plant.name, f"an arm with a compiled form ({joints})")
    law = runs[0].kernels.law
    params = _stack(runs, n)
    params[:, _ROW["unbounded"]] = joints
    groups = _time_function_groups(params)
    table = np.zeros((len(runs), 4, n))
    bounds = params[:, _ROW["bound"], 0]
    count = len(runs)
    stages = tableau.stages
    sensed = params[:, _ROW["sensed"], 0] != 0.0
    measured = bool(sensed.any())  # the log keeps q_m, q̇_m too (S24)
    blocks = len(_kernels.LOG_BLOCKS) * n + extra  # q takes nq columns
    width = 1 + blocks + nz + len(internal_names) * n + (nq + n) * measured
    noise = _noise_table(runs, n)
    n_steps = np.array([r.n_steps for r in runs], dtype=np.int64)
    max_steps = int(n_steps.max())
    buffers: list[Array | None] = [_touched((r.n_steps + 1, width)) for r in runs]
    direct = count == 1  # the kernels log straight into the run's own buffer
    if direct:
        chunk = max_steps + 1
        log = cast(Array, buffers[0]).reshape(chunk, 1, width)
    else:
        chunk = max(16, min(max_steps + 1, LOG_CHUNK_BYTES // (8 * width * count)))
        log = np.full((chunk, count, width), np.nan)
    counts = [0] * count
    failures: list[tuple[float, int, str] | None] = [None] * count

    # Per-position arrays (rebuilt when runs leave the batch).
    members = np.arange(count, dtype=np.int64)
    x = np.ascontiguousarray(np.stack([r.x0 for r in runs]), dtype=float)
    derivs = ws = io = np.empty(0)
    io_t: tuple[Array, ...] = ()  # (n, m) column-major views of io for the batch calls
    io_1: tuple[Array, ...] = ()  # (n,) views of io for one position

    def allocate(m: int) -> None:
        nonlocal derivs, ws, io, io_t, io_1
        derivs = np.zeros((stages, m, nx - extra))
        ws = np.zeros((m, nx + len(_kernels.WS_BLOCKS) * n))
        io = np.zeros((6, m, nq))  # q in io[0], io[4] (nq); q̇, torques in the first n
        io_t = tuple(io[i].T if i in (0, 4) else io[i, :, :n].T for i in range(6))
        io_1 = (io[0, 0], io[1, 0, :n], io[2, 0, :n], io[4, 0], io[5, 0, :n]) if m else ()

    allocate(count)
    single = count == 1  # one position left: Pinocchio's plain calls (same numbers)
    # ModelPool copies the model once per thread; a batch of one never needs them.
    nominal_pool = pin.ModelPool(nominal, threads) if count > 1 else None
    plant_pool = pin.ModelPool(plant, threads) if count > 1 else None
    nominal_data, plant_data = nominal.createData(), plant.createData()
    serial = (
        _kernels.stage_command,
        _kernels.plant_input,
        _kernels.stage_derivative,
        _kernels.step_update,
    )
    threaded = serial
    if threads > 1:  # numba's threads for the kernels, as Pinocchio's for its calls
        threaded = (
            _kernels.stage_command_threaded,
            _kernels.plant_input_threaded,
            _kernels.stage_derivative_threaded,
            _kernels.step_update_threaded,
        )
    kernels = serial if single else threaded
    a_tab = [np.ascontiguousarray(row, dtype=float) for row in tableau.a]
    b_tab = np.ascontiguousarray(tableau.b, dtype=float)
    c_tab = [float(c) for c in tableau.c]
    rnea, aba = pin.rnea, pin.aba
    rnea_batch, aba_batch = pin.rneaInParallel, pin.abaInParallel
    report_every = max(1, max_steps // 100)

    def evaluate(stage: int, t: float, row: int, k: int) -> None:
        stage_command, plant_input, stage_derivative, _ = kernels
        stage_command(
            stage, t, h, x, derivs, a_tab[stage], ws, io, members, law, params, groups, table,
            noise, k,
        )  # fmt: skip
        # The nominal RNEA at what the controller reads, the plant's ABA at the true state.
        if single:
            q_m, v_m, u1, q1, v1 = io_1
            tau = rnea(nominal, nominal_data, q_m, v_m, u1)
            plant_input(t, tau, ws, io, members, params, groups, table, row >= 0)
            acc = aba(plant, plant_data, q1, v1, u1, _WORLD)
        else:
            rnea_batch(threads, nominal_pool, io_t[0], io_t[1], io_t[2], io_t[3])
            plant_input(t, io[3], ws, io, members, params, groups, table, row >= 0)
            aba_batch(threads, plant_pool, io_t[4], io_t[5], io_t[2], io_t[3])
            acc = io[3]
        stage_derivative(stage, acc, ws, derivs, members, law, params, log, row, t)

    first = 0  # sample of the log chunk's row 0

    def flush(stop: int) -> None:
        """Copy the chunk's samples [first, stop) to the runs' buffers."""
        if not direct:
            for p, b in enumerate(members):
                cast(Array, buffers[b])[first:stop] = log[: stop - first, p]

    def keep(mask: Array) -> int:
        """Drop the positions not in ``mask`` (with their stage-0 derivatives).

        Returns the next step at which a remaining run ends (-1 when none is left).
        """
        nonlocal members, x, single, kernels
        members = members[mask]
        single = members.size == 1
        kernels = serial if single else threaded
        x = np.ascontiguousarray(x[mask])
        kept = derivs[:, mask]
        allocate(members.size)
        derivs[:] = kept
        return int(n_steps[members].min()) if members.size else -1

    next_end = int(n_steps.min())
    threaded_kernels = threads > 1 and _kernels.NUMBA_ENABLED
    restore = _set_numba_threads(threads) if threaded_kernels else None
    try:
        for k in range(max_steps + 1):
            t = k * h
            if k - first == chunk:
                flush(k)
                first = k
            evaluate(0, t, k - first, k)
            if k == next_end:  # some runs wrote their last sample
                ending = n_steps[members] == k
                flush(k + 1)
                first = k + 1
                for b in members[ending]:
                    counts[b] = k + 1
                next_end = keep(~ending)
                if members.size == 0:
                    break
            for i in range(1, stages):
                evaluate(i, t + c_tab[i] * h, -1, k)
            if kernels[3](h, x, derivs, b_tab, members, params):
                flush(k + 1)
                first = k + 1
                diverged = _kernels.out_of_bounds(x[:, extra:], n, bounds[members])
                for p in np.flatnonzero(diverged):
                    b = int(members[p])
                    found = check_state(x[p, nq : nq + n], x[p, nq:], float(bounds[b]))
                    joint, reason = found if found is not None else (0, "non-finite state")
                    counts[b], failures[b] = k + 1, ((k + 1) * h, joint, reason)
                next_end = keep(~diverged)
                if members.size == 0:
                    break
            if progress is not None and k % report_every == 0:
                progress(k / max_steps)
    finally:
        if restore is not None:
            _set_numba_threads(restore)
    outcomes = []
    for b in range(count):
        buffer = cast(Array, buffers[b])
        kept = buffer[: counts[b]]
        if counts[b] < buffer.shape[0]:  # ended early: do not keep the unused rows alive
            kept = kept.copy()
        fields = log_fields(kept, n, nz, internal_names, measured=measured, nq=nq)
        if not sensed[b]:  # no sensor fault: the Result reads q, q̇ as measured
            fields.pop("q_measured", None)
            fields.pop("v_measured", None)
        outcomes.append(Outcome(counts[b], failures[b], fields))
        buffers[b] = None  # the Result's arrays (views) now own the log
    return outcomes


def log_fields(
    log: Array,
    n: int,
    nz: int,
    internal_names: tuple[str, ...],
    *,
    measured: bool = False,
    nq: int | None = None,
) -> dict[str, Any]:
    """Split a run's log matrix (samples, width) into the Result's arrays.

    The arrays are views of ``log`` (column blocks: each row of one is contiguous), so the
    log is not copied again; ``t`` and ``saturated`` are new arrays. ``measured``: the rows
    end with q_m, q̇_m (S24). ``nq``: the width of q (default n; more with continuous joints).
    """
    names = (*ARRAY_FIELDS, *internal_names, *(MEASURED_FIELDS if measured else ()))
    widths = (
        1, n if nq is None else nq, *(n,) * (len(_kernels.LOG_BLOCKS) - 1), nz,
        *(n,) * len(internal_names), *((n if nq is None else nq, n) if measured else ()),
    )  # fmt: skip
    fields: dict[str, Any] = {}
    start = 0
    for name, width in zip(names, widths, strict=True):
        fields[name] = log[:, start : start + width]
        start += width
    fields["t"] = fields["t"][:, 0].copy()
    fields["saturated"] = fields["saturated"] != 0.0
    fields["internals"] = {name: fields.pop(name) for name in internal_names}
    return fields
