"""Store the generic path's results of the laws the compiled engine learns (issue 19).

Run once on the code *before* the compiled laws (commit named in the file), so the
matrix test compares the compiled path against results it did not produce:

    python tests/data/make_generic_path_results.py tests/data/generic_path_results.npz
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np

import pinftc
from pinftc.faults import Bias, LossOfEffectiveness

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


def main(path: str) -> None:
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()
    arrays: dict[str, np.ndarray] = {"commit": np.array(commit)}
    for key, (scenario, controller) in cases().items():
        result = pinftc.simulate(scenario, controller, compiled=False)
        keep = np.unique(np.r_[np.arange(0, result.t.size, EVERY), result.t.size - 1])
        for field in ("t", "q", "v", "tau", "tau_applied", "controller_state"):
            arrays[f"{key}/{field}"] = np.asarray(getattr(result, field))[keep]
        print(key, result.status, result.t.size)
    np.savez_compressed(path, **arrays)


if __name__ == "__main__":
    main(sys.argv[1])
