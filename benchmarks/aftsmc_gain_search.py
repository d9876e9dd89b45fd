"""The search behind ``AFTSMCGains.tuned()``: a grid on the paper scenario, then refinement.

Run: ``python benchmarks/aftsmc_gain_search.py [out.json]`` (1756 runs, about 7 minutes here).

Everything not searched stays at the paper's values, λ = 0.9, k = 10, and the SPEC
defaults η = 0.5, ι_a = 1, ρ̂(0) = 0; every run is ``paper_scenario(fault_rate=1)``.

1. **Coarse grid** (:data:`GRID`): α ∈ {0.02, 1, 5}, β ∈ {5, 20, 200}, c1 ∈ {1, 5, 20},
   c2 ∈ {0.01, 0.1, 1}, ε ∈ {1, 10}: 162 runs.
2. **Refinement rounds.** Around the best point so far, every gain at {g/r, g, g·r}
   (3^5 = 243 points, those already run are not rerun). A gain that is the largest (or
   smallest) value tried so far is thereby extended beyond the edge. Rounds with r = 2
   repeat until the best point is the centre of its own neighbourhood (the optimum is
   interior on that lattice), then rounds with r = √2 the same way (at most
   :data:`MAX_ROUNDS` rounds each). Ties keep the point found first.

Admissible: the run completes, its peak torques are no larger than those of the paper's
gains on each joint, and its chattering index is at most twice theirs. Score (lower is
better): the geometric mean of the ratios to the paper's gains of convergence_time_e1,
convergence_time_e2, steady_state_error_e1 (pre-fault) and
post_fault_steady_state_error_e1. The paper's Table 2 plays no part.

The final lines say whether the winner is interior: for each gain, whether values below
and above it were tried with the other gains at the winner's values.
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
SHOWN = (*SCORED, "peak_u1", "peak_u2", "chattering_index")
MAX_ROUNDS = 8

Point = tuple[float, ...]


def metrics(scenario: pinftc.Scenario, gains: AFTSMCGains) -> tuple[str, dict[str, float]]:
    result = pinftc.simulate(scenario, "aftsmc", gains=gains, raise_on_divergence=False)
    return result.status, result.metrics().values


class Search:
    """Evaluated points (cached) and the best admissible one."""

    def __init__(self) -> None:
        self.scenario = pinftc.paper_scenario(fault_rate=1.0)
        _, self.base = metrics(self.scenario, AFTSMCGains.paper())
        self.rows: dict[Point, dict[str, object]] = {}

    def score(self, status: str, m: dict[str, float]) -> float:
        base = self.base
        admissible = (
            status == "completed"
            and m["peak_u1"] <= base["peak_u1"]
            and m["peak_u2"] <= base["peak_u2"]
            and m["chattering_index"] <= 2.0 * base["chattering_index"]
            and all(math.isfinite(m[k]) for k in SCORED)
        )
        if not admissible:
            return math.inf
        logs = [math.log(max(m[k], 1e-12) / base[k]) for k in SCORED]
        return math.exp(sum(logs) / len(SCORED))

    def run(self, point: Point, stage: str) -> None:
        point = tuple(float(f"{x:.6g}") for x in point)
        if point in self.rows:
            return
        params = dict(zip(GRID, point, strict=True))
        status, m = metrics(self.scenario, AFTSMCGains.paper().__class__(**params))
        score = self.score(status, m)
        self.rows[point] = {"params": params, "stage": stage, "status": status,
                            "score": score, "metrics": m}  # fmt: skip
        shown = {k: round(m[k], 6) for k in SHOWN}
        finite = round(score, 4) if math.isfinite(score) else None
        print(json.dumps({"stage": stage, **params, "score": finite, **shown}), flush=True)

    def best(self) -> Point:
        # min() keeps the first of equal scores: a tie does not move the centre.
        return min(self.rows, key=lambda p: self.rows[p]["score"])  # type: ignore[arg-type, return-value]


def neighbourhood(centre: Point, ratio: float) -> list[Point]:
    return list(itertools.product(*[(c / ratio, c, c * ratio) for c in centre]))


def interior(search: Search, point: Point) -> dict[str, str]:
    """Per gain: values tried below/above the winner with the other gains at its values."""
    out: dict[str, str] = {}
    for i, name in enumerate(GRID):
        line = [p for p in search.rows if all(p[j] == point[j] for j in range(len(GRID)) if j != i)]
        below = [p[i] for p in line if p[i] < point[i]]
        above = [p[i] for p in line if p[i] > point[i]]
        low = f"{max(below):g} below" if below else "nothing below: EDGE"
        high = f"{min(above):g} above" if above else "nothing above: EDGE"
        out[name] = f"tried {low}, {high}"
    return out


def main() -> None:
    warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 is the paper's own value
    search = Search()
    for values in itertools.product(*GRID.values()):
        search.run(values, "coarse")
    coarse_best = search.best()
    rounds: dict[str, int] = {}
    for label, ratio in (("x2", 2.0), ("sqrt2", math.sqrt(2.0))):
        rounds[label] = 0
        while rounds[label] < MAX_ROUNDS:
            centre = search.best()
            rounds[label] += 1
            for point in neighbourhood(centre, ratio):
                search.run(point, f"refine-{label}-{rounds[label]}")
            if search.best() == centre:
                break
    winner = search.best()
    row = search.rows[winner]
    admissible = sum(math.isfinite(r["score"]) for r in search.rows.values())  # type: ignore[arg-type]
    print("baseline (paper gains):", json.dumps(search.base))
    print("coarse-grid best:", json.dumps(dict(zip(GRID, coarse_best, strict=True))),
          "score", search.rows[coarse_best]["score"])  # fmt: skip
    print(f"runs: {len(search.rows)} ({admissible} admissible), rounds: {rounds}")
    print("best:", json.dumps(row["params"]), "score", row["score"])
    print("best metrics:", json.dumps(row["metrics"]))
    for name, verdict in interior(search, winner).items():
        print(f"  {name}: {verdict}")
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as fh:
            payload = {"baseline": search.base, "winner": row, "rows": list(search.rows.values())}
            json.dump(payload, fh, indent=1, default=str)


if __name__ == "__main__":
    main()
