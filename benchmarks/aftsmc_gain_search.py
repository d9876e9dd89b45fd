"""The search behind ``AFTSMCGains.tuned()``: a small grid on the paper scenario.

Run: ``python benchmarks/aftsmc_gain_search.py [out.json]`` (about a minute).

Grid (everything else at the paper's values, λ = 0.9, k = 10, and the SPEC defaults
η = 0.5, ι_a = 1, ρ̂(0) = 0): α ∈ {0.02, 1, 5}, β ∈ {5, 20, 200}, c1 ∈ {1, 5, 20},
c2 ∈ {0.01, 0.1, 1}, ε ∈ {1, 10}: 162 runs of ``paper_scenario(fault_rate=1)``.

Admissible: the run completes, its peak torques are no larger than those of the paper's
gains on each joint, and its chattering index is at most twice theirs. Score (lower is
better): the geometric mean of the ratios to the paper's gains of convergence_time_e1,
convergence_time_e2, steady_state_error_e1 (pre-fault) and
post_fault_steady_state_error_e1. The paper's Table 2 plays no part.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
import warnings

import pinftc
from pinftc import AFTSMCGains, PinftcWarning

GRID: dict[str, list[float]] = {
    "alpha": [0.02, 1.0, 5.0],
    "beta": [5.0, 20.0, 200.0],
    "c1": [1.0, 5.0, 20.0],
    "c2": [0.01, 0.1, 1.0],
    "epsilon": [1.0, 10.0],
}
SCORED = (
    "convergence_time_e1",
    "convergence_time_e2",
    "steady_state_error_e1",
    "post_fault_steady_state_error_e1",
)


def metrics(scenario: pinftc.Scenario, gains: AFTSMCGains) -> tuple[str, dict[str, float]]:
    result = pinftc.simulate(scenario, "aftsmc", gains=gains, raise_on_divergence=False)
    return result.status, result.metrics().values


def main() -> None:
    warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 is the paper's own value
    scenario = pinftc.paper_scenario(fault_rate=1.0)
    _, base = metrics(scenario, AFTSMCGains.paper())
    rows = []
    for values in itertools.product(*GRID.values()):
        params = dict(zip(GRID, values, strict=True))
        status, m = metrics(scenario, AFTSMCGains.paper().__class__(**params))
        admissible = (
            status == "completed"
            and m["peak_u1"] <= base["peak_u1"]
            and m["peak_u2"] <= base["peak_u2"]
            and m["chattering_index"] <= 2.0 * base["chattering_index"]
            and all(math.isfinite(m[k]) for k in SCORED)
        )
        score = (
            math.exp(sum(math.log(max(m[k], 1e-12) / base[k]) for k in SCORED) / len(SCORED))
            if admissible
            else math.inf
        )
        rows.append({"params": params, "status": status, "score": score, "metrics": m})
        print(
            json.dumps(
                {
                    **params,
                    "score": round(score, 4) if math.isfinite(score) else None,
                    **{
                        k: round(m[k], 6)
                        for k in (*SCORED, "peak_u1", "peak_u2", "chattering_index")
                    },
                }
            ),
            flush=True,
        )
    rows.sort(key=lambda r: r["score"])
    print("baseline (paper gains):", json.dumps({k: base[k] for k in (*SCORED, "peak_u1")}))
    print("best:", json.dumps(rows[0]["params"]), "score", rows[0]["score"])
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as fh:
            json.dump({"baseline": base, "rows": rows}, fh, indent=1, default=str)


if __name__ == "__main__":
    main()
