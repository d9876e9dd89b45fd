"""Cross-check of ``pinftc tune``: the former grid search for AFTSMC gains, then refinement.

``AFTSMCGains.tuned()`` no longer comes from here: it is the fair-comparison search
(``pinftc tune``, :data:`pinftc.tuning.FAIR`) applied to AFTSMC, the same procedure every
controller gets. This script stays as an independent cross-check of that search: a
brute-force grid with different rules (both experiments, five ratios). Its last winner,
α = 7.07, β = 5, c1 = 100, c2 = 0.3, ε = 42.4 (peak u1 1482 N m, chattering 623 N m/s,
convergence time e1 0.139 s, errors below 1e-4 rad) also meets the fair budget and scores
0.139 s by ``pinftc tune``'s objective, against 0.1595 s for the 100-trial TPE result:
the grid's 1465 simulations found a slightly better point than TPE's 100.

Run: ``python benchmarks/aftsmc_gain_search.py [out.json]`` (two worker processes; last
run: 1021 points, 1465 simulations of 10 s, about 4 minutes on two cores).

Everything not searched stays at the paper's values, λ = 0.9, k = 10, and the docs/method.md
defaults η = 0.5, ι_a = 1, ρ̂(0) = 0. The two experiments are the paper's:
``paper_scenario(fault_rate=1)`` (ι = 1, scored) and ``paper_scenario(fault_rate=10)``
(ι = 10, acceptance only). The paper's gains (:meth:`AFTSMCGains.paper`) are run once in
each experiment as the reference the ratios below are taken against; the paper's Table 2
values are not points of the grid and do not seed the refinement.

Rules
-----
1. **Coarse grid** (:data:`GRID`): α ∈ {0.1, 1, 5}, β ∈ {5, 20, 100},
   c1 ∈ {1, 5, 20, 100}, c2 ∈ {0.003, 0.03, 0.3}, ε ∈ {3, 10, 30}: 324 points.
2. **Refinement rounds.** Around the best point so far, every gain at {g/r, g, g·r}
   (3^5 = 243 points; those already run are not rerun). A gain at the largest (or
   smallest) value tried so far is thereby extended beyond the edge. Rounds with r = 2
   repeat until the best point is the centre of its own neighbourhood, then rounds with
   r = √2 the same way (at most :data:`MAX_ROUNDS` rounds each). Ties keep the point
   found first.
3. **Acceptance** (a point that fails any rule is inadmissible, score ∞), in *both*
   experiments (ι = 10 is run only for points that pass at ι = 1):

   * the run completes and every scored metric is finite (both errors converge into
     their bands before the fault);
   * peak commanded |τ_i| over the whole run ≤ the URDF effort limit of joint i
     (``load_robot("two_link").effort_limit`` = 1500, 500 N m), so the set is realisable
     on the shipped arm without saturation;
   * chattering index ≤ 2 × that of the paper's gains in the same experiment.
4. **Score** (ι = 1 run, lower is better): the geometric mean of five ratios to the
   paper's gains, convergence_time_e1, convergence_time_e2, steady_state_error_e1
   (pre-fault), post_fault_steady_state_error_e1 and post_fault_peak_e1, where every
   position error is first floored at :data:`E1_FLOOR` = 1e-4 rad (on both sides of the
   ratio). Why 1e-4 rad: it is the resolution of a 16-bit joint encoder
   (2π / 2^16 = 9.6e-5 rad), so smaller errors could not be measured, let alone
   exploited, on a real arm; below it 1e-8 against 1e-7 rad is numerical, not tracking.
   Once a point tracks to within the floor, the score only rewards faster convergence
   and (above the floor) a smaller post-fault transient.

The final lines say, for each gain, what lies one lattice step below and above the
winner with the other gains fixed: a worse score (the optimum is interior in that gain)
or an inadmissible point and the rule it breaks (the optimum sits on that acceptance
boundary).
"""

from __future__ import annotations

import itertools
import json
import math
import multiprocessing
import sys
import warnings
from typing import Any

import pinftc
from pinftc import AFTSMCGains, PinftcWarning

GRID: dict[str, list[float]] = {
    "alpha": [0.1, 1.0, 5.0],
    "beta": [5.0, 20.0, 100.0],
    "c1": [1.0, 5.0, 20.0, 100.0],
    "c2": [0.003, 0.03, 0.3],
    "epsilon": [3.0, 10.0, 30.0],
}
FAULT_RATES = (1.0, 10.0)
E1_FLOOR = 1e-4  # [rad], ~ one count of a 16-bit encoder
TIMES = ("convergence_time_e1", "convergence_time_e2")
ERRORS = ("steady_state_error_e1", "post_fault_steady_state_error_e1", "post_fault_peak_e1")
SCORED = (*TIMES, *ERRORS)
SHOWN = (*SCORED, "peak_u1", "peak_u2", "chattering_index")
MAX_ROUNDS = 8
PROCESSES = 2

Point = tuple[float, ...]
Metrics = dict[str, float]

_SCENARIOS: dict[float, pinftc.Scenario] = {}
_BASE: dict[float, Metrics] = {}
_LIMIT: list[float] = []


def run_metrics(scenario: pinftc.Scenario, gains: AFTSMCGains) -> tuple[str, Metrics]:
    result = pinftc.simulate(scenario, "aftsmc", gains=gains, raise_on_divergence=False)
    return result.status, result.metrics().values


def _setup() -> None:
    """Per process: the two scenarios, the paper gains' reference metrics, the limits."""
    warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 is the paper's own value
    for rate in FAULT_RATES:
        _SCENARIOS[rate] = pinftc.paper_scenario(fault_rate=rate)
        _BASE[rate] = run_metrics(_SCENARIOS[rate], AFTSMCGains.paper())[1]
    _LIMIT[:] = [float(x) for x in pinftc.load_robot("two_link").effort_limit]


def rejection(status: str, m: Metrics, rate: float) -> str | None:
    """The first acceptance rule the run breaks, or None."""
    if status != "completed":
        return f"iota={rate:g}: {status}"
    for k in SCORED:
        if not math.isfinite(m[k]):
            return f"iota={rate:g}: {k} not finite"
    for i, limit in enumerate(_LIMIT, start=1):
        if m[f"peak_u{i}"] > limit:
            return f"iota={rate:g}: peak_u{i} {m[f'peak_u{i}']:.0f} > {limit:.0f} N m"
    cap = 2.0 * _BASE[rate]["chattering_index"]
    if m["chattering_index"] > cap:
        return f"iota={rate:g}: chattering {m['chattering_index']:.0f} > {cap:.0f} N m/s"
    return None


def score(m: Metrics, base: Metrics) -> float:
    logs = [math.log(m[k] / base[k]) for k in TIMES]
    logs += [math.log(max(m[k], E1_FLOOR) / max(base[k], E1_FLOOR)) for k in ERRORS]
    return math.exp(sum(logs) / len(logs))


def evaluate(point: Point) -> dict[str, Any]:
    params = dict(zip(GRID, point, strict=True))
    gains = AFTSMCGains(**params)
    row: dict[str, Any] = {"params": params, "score": math.inf, "reject": None, "metrics": {}}
    for rate in FAULT_RATES:
        status, m = run_metrics(_SCENARIOS[rate], gains)
        row["metrics"][f"iota={rate:g}"] = m
        row["reject"] = rejection(status, m, rate)
        if row["reject"]:
            return row
    row["score"] = score(row["metrics"]["iota=1"], _BASE[1.0])
    return row


class Search:
    """Evaluated points (cached) and the best admissible one."""

    def __init__(self, pool: Any) -> None:
        self.pool = pool
        self.rows: dict[Point, dict[str, Any]] = {}

    def run(self, points: list[Point], stage: str) -> None:
        fresh = []
        for p in points:
            key = tuple(float(f"{x:.6g}") for x in p)
            if key not in self.rows and key not in fresh:
                fresh.append(key)
        for key, row in zip(fresh, self.pool.map(evaluate, fresh, chunksize=4), strict=True):
            row["stage"] = stage
            self.rows[key] = row
            m = row["metrics"]["iota=1"]
            shown = {k: round(m[k], 6) for k in SHOWN if k in m}
            s = round(row["score"], 4) if math.isfinite(row["score"]) else None
            print(json.dumps({"stage": stage, **row["params"], "score": s,
                              "reject": row["reject"], **shown}), flush=True)  # fmt: skip

    def best(self) -> Point:
        # min() keeps the first of equal scores: a tie does not move the centre.
        return min(self.rows, key=lambda p: self.rows[p]["score"])


def neighbourhood(centre: Point, ratio: float) -> list[Point]:
    return list(itertools.product(*[(c / ratio, c, c * ratio) for c in centre]))


def neighbours(search: Search, point: Point) -> dict[str, str]:
    """Per gain: the nearest tried values below/above the winner, the others fixed."""
    out: dict[str, str] = {}
    for i, name in enumerate(GRID):
        line = [p for p in search.rows if all(p[j] == point[j] for j in range(len(GRID)) if j != i)]
        parts = []
        for side, pick in (("below", max), ("above", min)):
            values = [p for p in line if (p[i] < point[i] if side == "below" else p[i] > point[i])]
            if not values:
                parts.append(f"nothing {side}: EDGE")
                continue
            p = pick(values, key=lambda q: q[i])
            row = search.rows[p]
            what = row["reject"] or f"score {row['score']:.4f}"
            parts.append(f"{side} {p[i]:g}: {what}")
        out[name] = "; ".join(parts)
    return out


def main() -> None:
    _setup()
    with multiprocessing.get_context("fork").Pool(PROCESSES, initializer=_setup) as pool:
        search = Search(pool)
        search.run(list(itertools.product(*GRID.values())), "coarse")
        coarse_best = search.best()
        rounds: dict[str, int] = {}
        for label, ratio in (("x2", 2.0), ("sqrt2", math.sqrt(2.0))):
            rounds[label] = 0
            while rounds[label] < MAX_ROUNDS:
                centre = search.best()
                rounds[label] += 1
                search.run(neighbourhood(centre, ratio), f"refine-{label}-{rounds[label]}")
                if search.best() == centre:
                    break
    winner = search.best()
    row = search.rows[winner]
    admissible = sum(math.isfinite(r["score"]) for r in search.rows.values())
    print("baseline (paper gains):", json.dumps({f"iota={r:g}": _BASE[r] for r in FAULT_RATES}))
    print("coarse-grid best:", json.dumps(dict(zip(GRID, coarse_best, strict=True))),
          "score", search.rows[coarse_best]["score"])  # fmt: skip
    print(f"runs: {len(search.rows)} points ({admissible} admissible), rounds: {rounds}")
    print("best:", json.dumps(row["params"]), "score", row["score"])
    print("best metrics:", json.dumps(row["metrics"]))
    for name, verdict in neighbours(search, winner).items():
        print(f"  {name}: {verdict}")
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as fh:
            payload = {
                "baseline": {f"iota={r:g}": _BASE[r] for r in FAULT_RATES},
                "winner": row,
                "rows": list(search.rows.values()),
            }
            json.dump(payload, fh, indent=1, default=str)


if __name__ == "__main__":
    main()
