"""Speed of pinftc's AFTSMC and simulator against a minimal hand-written loop (issue 2).

Prints one table, everything measured side by side in this run, for the two-link arm
(paper scenario, docs/method.md §7) and the 7-dof panda (an equivalent scenario: sinusoidal
reference about the ready posture, same h = 5e-4 s, 10 s, BS3, loss of effectiveness
from 5 s):

* AFTSMC evaluation [µs]: median over many calls of ``torque()`` + ``state_derivative()``
  (the Controller interface: one fused kernel, one nominal RNEA, one kernel), and of the
  same law inside the simulator's compiled loop (stage kernel + RNEA + stage kernel);
* wall time [s] of the whole 10 s run through ``pinftc.simulate`` (60,000 controller and
  plant evaluations, results, faults, disturbance and metrics bookkeeping), for AFTSMC and
  computed torque on the compiled path, and for AFTSMC forced onto the generic path;
* the yardstick: :func:`minimal_loop`, a plain Pinocchio + NumPy BS3 loop running computed
  torque (S21) on the same arm, nominal RNEA + plant ABA per stage, no bookkeeping;
* numba first-call latency (fresh interpreter, empty and warm compile cache).

Targets (issue 2): AFTSMC evaluation <= 10 µs on the panda; pinftc's simulation of the
scenario within 1.2x of the minimal loop. Usage::

    python benchmarks/bench_simulation.py [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

import pinftc
from pinftc import _kernels
from pinftc.defaults import home_posture

STEP = 5e-4
DURATION = 10.0
EVAL_TARGET_US = 10.0
RATIO_TARGET = 1.2


# ------------------------------------------------------------------- scenarios


def panda_scenario() -> pinftc.Scenario:
    """The paper scenario's equivalent on the panda (7 dof, fingers locked)."""
    robot = pinftc.load_robot("panda")
    n = robot.nv
    centre = home_posture(robot)  # inside the joint limits (neutral is not, for joint 4)
    reference = pinftc.references.SinusoidalReference(
        amplitude=np.full(n, 0.3),
        frequency=np.linspace(1.0, 2.0, n),
        phase=np.zeros(n),
        offset=centre,
    )
    return pinftc.Scenario(
        robot=robot,
        nominal=robot.scaled(0.98),
        reference=reference,
        q0=centre + 0.1,
        v0=np.zeros(n),
        duration=DURATION,
        step=STEP,
        integrator="bs3",
        faults=(pinftc.faults.LossOfEffectiveness(kappa=0.3, onset=5.0, rate=1.0),),
        disturbance=pinftc.disturbances.SinusoidalDisturbance(
            amplitude=np.full(n, 1.0), frequency=math.pi
        ),
        name="panda-sinusoid",
    )


def scenarios() -> dict[str, pinftc.Scenario]:
    return {
        "two_link": pinftc.paper_scenario(duration=DURATION, step=STEP),
        "panda": panda_scenario(),
    }


# ------------------------------------------------------------------- the yardstick


def minimal_loop(scenario: pinftc.Scenario, kp: float = 100.0, kd: float = 20.0) -> np.ndarray:
    """Computed torque (S21) with BS3, written plainly: RNEA (nominal) + ABA (plant) per stage.

    Same reference, initial state, step and duration as ``scenario``; no fault, no
    disturbance, no logging beyond the configuration at every step.
    """
    plant, nominal = scenario.robot.model, scenario.nominal.model
    plant_data, nominal_data = plant.createData(), nominal.createData()
    ref = scenario.reference
    amp, freq, phase, offset = ref.amplitude, ref.frequency, ref.phase, ref.offset
    h = scenario.step
    n_steps = int(round(scenario.duration / h))

    def acceleration(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        arg = freq * t + phase
        s = np.sin(arg)
        qd = offset + amp * s
        vd = amp * freq * np.cos(arg)
        ad = -amp * freq * freq * s
        tau = pin.rnea(nominal, nominal_data, q, v, ad - kd * (v - vd) - kp * (q - qd))
        return pin.aba(plant, plant_data, q, v, tau)

    q = scenario.q0.copy()
    v = scenario.v0.copy()
    qs = np.empty((n_steps + 1, q.size))
    qs[0] = q
    for k in range(n_steps):
        t = k * h
        a1 = acceleration(t, q, v)
        q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
        a2 = acceleration(t + 0.5 * h, q2, v2)
        q3, v3 = q + 0.75 * h * v2, v + 0.75 * h * a2
        a3 = acceleration(t + 0.75 * h, q3, v3)
        q = q + h * (2 / 9 * v + 1 / 3 * v2 + 4 / 9 * v3)
        v = v + h * (2 / 9 * a1 + 1 / 3 * a2 + 4 / 9 * a3)
        qs[k + 1] = q
    return qs


# ------------------------------------------------------------------- measurements


def per_call_us(func: Callable[[], object], calls: int, blocks: int) -> float:
    """Median over ``blocks`` of the mean time of ``calls`` calls [µs]."""
    func()
    times = []
    for _ in range(blocks):
        start = time.perf_counter()
        for _ in range(calls):
            func()
        times.append((time.perf_counter() - start) / calls)
    return statistics.median(times) * 1e6


def aftsmc_api_eval_us(scenario: pinftc.Scenario, calls: int, blocks: int) -> float:
    """torque() + state_derivative() through the Controller interface [µs]."""
    ctrl = pinftc.AFTSMC(scenario.nominal)
    rng = np.random.default_rng(0)
    n = ctrl.n
    q = scenario.robot.configuration(rng.uniform(-1, 1, n))
    v, e1, e2, a_d, de2 = (rng.uniform(-1, 1, n) for _ in range(5))
    z = np.concatenate((rng.uniform(-1, 1, n), [0.5]))

    def evaluate() -> object:
        _, aux = ctrl.torque(0.1, q, v, e1, e2, a_d, z)
        return ctrl.state_derivative(aux, de2, z)

    return per_call_us(evaluate, calls, blocks)


def aftsmc_loop_eval_us(scenario: pinftc.Scenario, calls: int, blocks: int) -> float:
    """The law as the compiled loop runs it: stage_command + nominal RNEA + stage_derivative [µs].

    (Reference, errors, law, RNEA, ż and the log row; not the fault, ABA or the step update.)
    """
    ctrl = pinftc.AFTSMC(scenario.nominal)
    ref = scenario.reference
    n, nz = ctrl.n, ctrl.n_states
    nx = 2 * n + nz
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (1, nx))
    derivs = np.zeros((3, 1, nx))
    a_row = np.zeros(3)
    ws = np.zeros((1, nx + len(_kernels.WS_BLOCKS) * n))
    io = np.zeros((6, 1, n))
    noise = np.zeros((1, 1, 2, n))  # no sensor noise
    members = np.zeros(1, dtype=np.int64)
    log = np.zeros((1, 1, 1 + len(_kernels.LOG_BLOCKS) * n + nz + 2 * n))
    # One run's parameter matrix (the reference rows and code; the law rows).
    params = np.zeros((1, len(_kernels.PARAM_ROWS), n))
    rows = ctrl.law_rows()
    params[0, : rows.shape[0]] = rows
    ref0 = _kernels.PARAM_ROWS.index("ref0")
    params[0, ref0 : ref0 + 4] = [ref.amplitude, ref.frequency, ref.phase, ref.offset]
    params[0, _kernels.PARAM_ROWS.index("ref_kind")] = _kernels.REF_SINUSOID
    q_stage, v_stage, a_cmd = io[0, 0], io[1, 0], io[2, 0]
    acc = rng.uniform(-1, 1, n)
    model, data = scenario.nominal.model, scenario.nominal.model.createData()
    stage_command, stage_derivative, rnea = (
        _kernels.stage_command,
        _kernels.stage_derivative,
        pin.rnea,
    )
    law = _kernels.LAW_AFTSMC
    groups = np.zeros((2, 1), dtype=np.int64)  # one run: its own reference group
    table = np.zeros((1, 4, n))

    def evaluate() -> object:
        stage_command(
            0, 0.1, STEP, x, derivs, a_row, ws, io, members, law, params, groups, table, noise, 0
        )
        tau = rnea(model, data, q_stage, v_stage, a_cmd)
        stage_derivative(0, acc, ws, derivs, members, law, params, log, 0, 0.1)
        return tau

    return per_call_us(evaluate, calls, blocks)


def through_generic_path(scenario: pinftc.Scenario) -> pinftc.Scenario:
    """The same run with the reference behind a callable, which has no compiled form.

    ``simulate`` then takes its generic path (every object called through its Python
    interface), as it does for user callables, other controllers and frozen sensors on nq != nv.
    """
    ref = scenario.reference
    wrapped = pinftc.references.CallableReference(ref.__call__, ref.n)
    return dataclasses.replace(scenario, reference=wrapped)


def wall_times(scenario: pinftc.Scenario, repeats: int) -> dict[str, float]:
    """Wall time [s] of the minimal loop and of pinftc runs, interleaved: best of ``repeats``.

    The best of several runs estimates the cost of the work itself; on a machine shared
    with other jobs the median mostly measures the neighbours.
    """
    generic = through_generic_path(scenario)
    runs: dict[str, list[float]] = {"minimal": [], "ctc": [], "aftsmc": [], "generic": []}
    for warm_up in (scenario, generic):  # compile / load kernels outside the timing
        pinftc.simulate(dataclasses.replace(warm_up, duration=0.01), "aftsmc")
    for _ in range(repeats):
        start = time.perf_counter()
        minimal_loop(scenario)
        runs["minimal"].append(time.perf_counter() - start)
        for key, run, controller in (
            ("ctc", scenario, "ctc"),
            ("aftsmc", scenario, "aftsmc"),
            ("generic", generic, "aftsmc"),
        ):
            start = time.perf_counter()
            result = pinftc.simulate(run, controller)
            result.metrics()
            runs[key].append(time.perf_counter() - start)
    return {key: min(values) for key, values in runs.items()}


def yardstick_agreement(scenario: pinftc.Scenario) -> float:
    """max |q_pinftc − q_minimal| for CTC without fault or disturbance (same work check)."""
    clean = pinftc.Scenario(
        robot=scenario.robot,
        nominal=scenario.nominal,
        reference=scenario.reference,
        q0=scenario.q0,
        v0=scenario.v0,
        duration=1.0,
        step=scenario.step,
    )
    q_minimal = minimal_loop(clean)
    return float(np.abs(pinftc.simulate(clean, "ctc").q - q_minimal).max())


_LATENCY_PROBE = """
import dataclasses, json, time
t0 = time.perf_counter()
import pinftc
t1 = time.perf_counter()
scenario = pinftc.paper_scenario(duration=0.01)
t2 = time.perf_counter()
pinftc.simulate(scenario, "aftsmc")
t3 = time.perf_counter()
pinftc.simulate(scenario, "aftsmc")
t4 = time.perf_counter()
ref = scenario.reference
generic = dataclasses.replace(
    scenario, reference=pinftc.references.CallableReference(ref.__call__, ref.n)
)
pinftc.simulate(generic, "aftsmc")
t5 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "first": t3 - t2, "second": t4 - t3, "generic": t5 - t4}))
"""


def first_call_latency() -> dict[str, float]:
    """Fresh interpreters: empty numba cache (compile), then warm cache (load) [s]."""
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold", "warm"):
            text = subprocess.run(
                [sys.executable, "-c", _LATENCY_PROBE],
                env=env,
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            probe = json.loads(text.strip().splitlines()[-1])
            out[f"{label}_first"] = probe["first"]
            out[f"{label}_generic"] = probe["generic"]
            out[f"{label}_import"] = probe["import"]
            out["second"] = probe["second"]
    return out


# ------------------------------------------------------------------- report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (~15 s)")
    parser.add_argument(
        "--json",
        metavar="PATH",
        help="also write the measurements to PATH (the docs' performance table reads "
        "benchmarks/results/bench_simulation.json)",
    )
    args = parser.parse_args(argv)
    repeats, calls, blocks = (2, 500, 11) if args.quick else (5, 2000, 31)

    load_before = os.getloadavg()[0]
    latency = first_call_latency()
    rows: dict[str, dict[str, float]] = {}
    for name, scenario in scenarios().items():
        walls = wall_times(scenario, repeats)
        rows[name] = {
            "api": aftsmc_api_eval_us(scenario, calls, blocks),
            "loop": aftsmc_loop_eval_us(scenario, calls, blocks),
            **walls,
            "agree": yardstick_agreement(scenario),
        }

    names = list(rows)
    label_width = 58

    def line(label: str, cells: list[str], target: str = "") -> None:
        print(f"{label:<{label_width}}" + "".join(f"{c:>12}" for c in cells) + f"  {target}")

    print(
        f"pinftc {pinftc.__version__}, pinocchio {pin.__version__}, numpy {np.__version__}, "
        f"numba {'on' if _kernels.NUMBA_ENABLED else 'OFF'}, {os.cpu_count()} cores; "
        f"BS3, h = {STEP:g} s, {DURATION:g} s ({3 * round(DURATION / STEP):,} evaluations); "
        f"{'quick' if args.quick else 'full'}: wall times best of {repeats} run(s); "
        f"load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after"
    )
    line("", names, "target")
    line("-" * label_width, ["-" * 10] * len(names))
    line(
        "AFTSMC eval, torque()+state_derivative() [µs, median]",
        [f"{rows[n]['api']:.2f}" for n in names],
        f"<= {EVAL_TARGET_US:g} (panda)",
    )
    line(
        "AFTSMC eval, in the compiled loop (kernels + RNEA) [µs]",
        [f"{rows[n]['loop']:.2f}" for n in names],
    )
    line("minimal Pinocchio+NumPy BS3 loop, CTC [s]", [f"{rows[n]['minimal']:.3f}" for n in names])
    line("pinftc.simulate, CTC, whole scenario [s]", [f"{rows[n]['ctc']:.3f}" for n in names])
    line("pinftc.simulate, AFTSMC, whole scenario [s]", [f"{rows[n]['aftsmc']:.3f}" for n in names])
    line(
        "  AFTSMC / minimal loop",
        [f"{rows[n]['aftsmc'] / rows[n]['minimal']:.2f}x" for n in names],
        f"<= {RATIO_TARGET:g}x",
    )
    line(
        "  per stage evaluation, AFTSMC run [µs]",
        [f"{rows[n]['aftsmc'] / (3 * DURATION / STEP) * 1e6:.2f}" for n in names],
    )
    line(
        "pinftc.simulate, AFTSMC, generic path (Python objects) [s]",
        [f"{rows[n]['generic']:.3f}" for n in names],
    )
    line(
        "check: max |q_pinftc - q_minimal|, CTC, 1 s, no fault [rad]",
        [f"{rows[n]['agree']:.1e}" for n in names],
    )
    print(
        f"numba first call (fresh interpreter, paper scenario 0.01 s): empty cache "
        f"{latency['cold_first']:.2f} s (compiling), warm cache {latency['warm_first']:.2f} s; "
        f"second call {latency['second'] * 1e3:.1f} ms; then a first generic-path run "
        f"{latency['cold_generic']:.2f} s / {latency['warm_generic']:.2f} s (empty / warm "
        f"cache: the Controller-API kernels); import pinftc {latency['warm_import']:.2f} s"
    )
    if args.json:
        import datetime

        from pinftc.result import atomic_write_text

        meta = {
            "date": datetime.date.today().isoformat(),
            "mode": "quick" if args.quick else "full",
            "repeats": repeats,
            "cores": os.cpu_count(),
            "load_before": round(load_before, 2),
            "load_after": round(os.getloadavg()[0], 2),
            "pinftc": pinftc.__version__,
            "pinocchio": pin.__version__,
            "numpy": np.__version__,
            "numba": bool(_kernels.NUMBA_ENABLED),
        }
        doc = {"meta": meta, "rows": rows, "latency": latency}
        atomic_write_text(Path(args.json), json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
