"""Store the generic path's results of the parts the compiled engine learns (issue 19).

Run once on the code *before* each part was compiled (commit named in the file), so the
matrix tests compare the compiled path against results it did not produce:

    python tests/data/make_generic_path_results.py tests/data/generic_path_results.npz
    python tests/data/make_generic_path_results.py tests/data/generic_fault_results.npz faults
    python tests/data/make_generic_path_results.py tests/data/generic_sensor_results.npz sensors
    python tests/data/make_generic_path_results.py tests/data/generic_windup_results.npz windup
    python tests/data/make_generic_path_results.py tests/data/generic_continuous_results.npz \
        continuous
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys

import numpy as np

import pinftc
from pinftc.faults import (
    Bias,
    Drift,
    Float,
    FrozenSensor,
    HardOver,
    Intermittent,
    LockInPlace,
    LossOfEffectiveness,
    SensorBias,
    SensorNoise,
)

CONTROLLERS = ("aftsmc", "ctc", "smc", "ref25", "ref27")
EVERY = 50  # keep every 50th sample (and the last)


def cases() -> dict[str, tuple[pinftc.Scenario, str]]:
    """Name -> (scenario, controller name)."""
    paper = pinftc.paper_scenario(duration=2.0)
    loe = LossOfEffectiveness(kappa=0.3, onset=1.0, rate=10.0)
    bias = Bias(bias=[20.0, -5.0], onset=1.0, rate=5.0, joints=[0, 1])
    panda = pinftc.default_scenario("panda", duration=0.5, fault_onset=0.25, step=5e-4)
    out = {}
    for name in CONTROLLERS:
        out[f"two_link-loe-{name}"] = (dataclasses.replace(paper, faults=(loe,)), name)
        out[f"two_link-bias-{name}"] = (dataclasses.replace(paper, faults=(bias,)), name)
        out[f"panda-loe-{name}"] = (panda, name)
    return out


def fault_cases() -> dict[str, tuple[pinftc.Scenario, str]]:
    """Name -> (scenario, controller name): every actuator fault kind, alone and combined."""
    paper = pinftc.paper_scenario(duration=2.0)
    kinds = {
        "drift": (Drift(slope=[40.0, -10.0], onset=0.7),),
        "drift-cap": (Drift(slope=200.0, cap=[30.0, 5.0], onset=0.7, joints=[1, 0]),),
        "lock": (LockInPlace(onset=1.0, joints=[0]),),
        "float": (Float(onset=1.0, joints=[1]),),
        "hard-over": (HardOver(onset=1.3),),
        "hard-over-minus": (HardOver(onset=1.3, sign=-1, joints=[1]),),
        "periodic-loe": (
            Intermittent(fault=LossOfEffectiveness(kappa=0.6, onset=0.5, rate=20.0), period=0.3,
                         duty=0.4),
        ),
        "windows-lock": (
            Intermittent(
                fault=LockInPlace(onset=0.4, joints=[0]), windows=[(0.6, 0.9), (1.2, 1.25)]
            ),
        ),
        "windows-hard-over": (
            Intermittent(fault=HardOver(onset=0.2, joints=[1]), windows=[(0.5, 0.51), (1.5, 1.7)]),
        ),
        "periodic-bias": (
            Intermittent(fault=Bias(bias=15.0, onset=0.3, rate=math.inf), period=0.25, duty=0.5),
        ),
        "loe-lock": (LossOfEffectiveness(kappa=0.5, onset=0.5), LockInPlace(onset=1.0, joints=[1])),
        "lock-then-float": (LockInPlace(onset=0.8), Float(onset=1.1, joints=[0])),
        "float-then-drift": (Float(onset=0.9, joints=[0]), Drift(slope=5.0, onset=0.4)),
    }  # fmt: skip
    out = {}
    for name, faults in kinds.items():
        for controller in ("aftsmc", "ctc"):
            out[f"two_link-{name}-{controller}"] = (
                dataclasses.replace(paper, faults=faults),
                controller,
            )
    panda = pinftc.default_scenario("panda", duration=0.5, fault_onset=0.25, step=5e-4)
    out["panda-lock-aftsmc"] = (
        dataclasses.replace(panda, faults=(LockInPlace(onset=0.2, joints=[1, 3]),)),
        "aftsmc",
    )
    out["panda-hard-over-ref25"] = (
        dataclasses.replace(panda, faults=(HardOver(onset=0.3, joints=[6]),)),
        "ref25",
    )
    return out


def sensor_cases() -> dict[str, tuple[pinftc.Scenario, str]]:
    """Name -> (scenario, controller name): every sensor fault kind, alone and combined."""
    paper = pinftc.paper_scenario(duration=2.0)
    kinds = {
        "bias": (SensorBias(bias=[0.02, -0.01], velocity_bias=0.05, onset=0.6),),
        "frozen": (FrozenSensor(onset=1.0003, joints=[1]),),
        "noise": (SensorNoise(std=1e-3, velocity_std=1e-2, seed=11, onset=0.3),),
        "windows-frozen": (
            Intermittent(fault=FrozenSensor(onset=0.2), windows=[(0.5, 0.55), (1.0, 1.02)]),
        ),
        "periodic-bias": (
            Intermittent(fault=SensorBias(bias=0.01, onset=0.1, joints=[0]), period=0.2,
                         duty=0.3),
        ),
        "bias-noise": (
            SensorBias(bias=0.01, onset=0.2),
            SensorNoise(std=5e-4, velocity_std=0.0, seed=3, onset=0.0, joints=[1]),
        ),
        "noise-frozen": (
            SensorNoise(std=1e-3, velocity_std=1e-3, seed=5, onset=0.4),
            FrozenSensor(onset=1.2, joints=[0]),
        ),
        "loe-bias": (LossOfEffectiveness(kappa=0.4, onset=0.5), SensorBias(bias=-0.02, onset=1.0)),
    }  # fmt: skip
    out = {}
    for name, faults in kinds.items():
        for controller in ("aftsmc", "ctc", "ref27"):
            out[f"two_link-{name}-{controller}"] = (
                dataclasses.replace(paper, faults=faults),
                controller,
            )
    panda = pinftc.default_scenario("panda", duration=0.5, fault_onset=0.25, step=5e-4)
    out["panda-noise-aftsmc"] = (
        dataclasses.replace(panda, faults=(SensorNoise(std=1e-4, velocity_std=1e-3, seed=1),)),
        "aftsmc",
    )
    return out


def windup_cases() -> dict[str, tuple[pinftc.Scenario, pinftc.Controller]]:
    """Name -> (scenario, controller): the AFTSMC with conditional anti-windup (S27), clipped."""
    import warnings

    from pinftc.controllers import AFTSMC, AFTSMCGains

    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # λ = 0.9, as in the paper
        gains = dataclasses.replace(AFTSMCGains.tuned(), anti_windup="conditional")
    for limits in ([300.0, 100.0], [900.0, 40.0]):
        scenario = dataclasses.replace(pinftc.paper_scenario(duration=2.0), saturation=limits)
        out[f"two_link-{int(limits[0])}"] = (scenario, AFTSMC(scenario.nominal, gains))
    panda = pinftc.default_scenario("panda", duration=0.5, fault_onset=0.25, step=5e-4)
    panda = dataclasses.replace(panda, saturation=[20.0, 30.0, 10.0, 20.0, 5.0, 5.0, 2.0])
    panda_gains = dataclasses.replace(
        pinftc.heuristic_gains(panda.nominal), anti_windup="conditional"
    )
    out["panda"] = (panda, AFTSMC(panda.nominal, panda_gains))
    return out


def continuous_cases() -> dict[str, tuple[pinftc.Scenario, str]]:
    """Name -> (scenario, controller name): kinova (continuous joints, nq = 9 != nv = 6)."""
    kinova = pinftc.default_scenario("kinova", duration=0.6, fault_onset=0.3, step=5e-4)
    out = {f"kinova-loe-{name}": (kinova, name) for name in ("aftsmc", "ctc", "ref27")}
    out["kinova-lock-aftsmc"] = (
        dataclasses.replace(kinova, faults=(LockInPlace(onset=0.2, joints=[0, 3]),)),
        "aftsmc",
    )
    bias = SensorBias(bias=[0.02, -0.01, 0.03, 0.0, 0.01, -0.02], velocity_bias=0.05,
                      onset=0.25)  # fmt: skip
    out["kinova-sensor-bias-aftsmc"] = (dataclasses.replace(kinova, faults=(bias,)), "aftsmc")
    return out


def main(path: str, which: str = "laws") -> None:
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    arrays: dict[str, np.ndarray] = {"commit": np.array(commit)}
    chosen = {
        "laws": cases, "faults": fault_cases, "sensors": sensor_cases, "windup": windup_cases,
        "continuous": continuous_cases,
    }[which]()  # fmt: skip
    for key, (scenario, controller) in chosen.items():
        result = pinftc.simulate(scenario, controller, compiled=False)
        keep = np.unique(np.r_[np.arange(0, result.t.size, EVERY), result.t.size - 1])
        fields = ("t", "q", "v", "tau", "tau_applied", "controller_state")
        if which in ("sensors", "continuous"):
            fields = (*fields, "q_measured", "v_measured")
        for field in fields:
            arrays[f"{key}/{field}"] = np.asarray(getattr(result, field))[keep]
        print(key, result.status, result.t.size)
    np.savez_compressed(path, **arrays)


if __name__ == "__main__":
    main(*sys.argv[1:])
