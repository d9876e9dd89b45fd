"""The Markdown report of ``pinftc reproduce``: the paper's Table 2 beside ours, read honestly.

:func:`render_report` turns a :class:`pinftc.paper.ReproduceSummary` into
``report.md``: what was run (scenario, every parameter), the interpretations of
docs/method.md section 9 that apply, Table 2 side by side, every metric, a plain reading
of where and why the numbers differ, the figures, and the metric definitions. The text is a function
of the results only (no dates, no paths of the output folder), so it is deterministic.
"""

from __future__ import annotations

import inspect
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pinftc.controllers import CONTROLLERS, AFTSMCGains
from pinftc.feasibility import feasibility
from pinftc.metrics import METRIC_DEFINITIONS, convergence_time
from pinftc.paper import (
    EXPERIMENTS,
    FAIR_SUFFIX,
    PAPER_TABLE2,
    TABLE2_METRICS,
    TUNED_KEY,
    ReproduceSummary,
)
from pinftc.result import Result
from pinftc.robot import _shipped_urdf_dir
from pinftc.tuning import E1_FLOOR

__all__ = ["metric_unit", "render_report"]

_PAPER_NAMES = {"aftsmc": "proposed", "ref25": "Ref. [25]", "ref27": "Ref. [27]"}
_METRIC_TITLES = {
    "convergence_time_e1": "convergence time e1 [s]",
    "convergence_time_e2": "convergence time e2 [s]",
    "steady_state_error_e1": "steady-state error e1 [rad]",
    "steady_state_error_e2": "steady-state error e2 [rad/s]",
    "peak_u1": "peak u1 [N m]",
    "peak_u2": "peak u2 [N m]",
}
_FIGURE_CAPTIONS = {
    "tracking": "joint angles against the reference",
    "errors": "tracking errors e1 and e2",
    "control": "commanded torques (control inputs)",
}


def metric_unit(key: str) -> str:
    """The unit of a metric, read from its definition in :data:`METRIC_DEFINITIONS`.

    Args:
        key: A metric key, e.g. ``"convergence_time_e1"`` or ``"peak_u3"``.

    Returns:
        The unit the definition states in brackets (``"s"``, ``"rad/s"``, ``"N m"``...), or
        ``"1"`` for a dimensionless metric (a definition without a bracketed unit) and for
        a key without a definition.

    Example:
        >>> metric_unit("peak_u2")
        'N m'
        >>> metric_unit("saturation_duty")
        '1'
    """
    definition = METRIC_DEFINITIONS.get(re.sub(r"^peak_u\d+$", "peak_u{i}", key), "")
    units = re.findall(r"\[([^\[\]]+)\]", definition)
    return units[-1] if units else "1"


def _fmt(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    return f"{x:.4g}"


def _metric(x: float | None) -> str:
    """A metric value: "never" for inf (a fault never detected), "n/a" for NaN (undefined)."""
    return "never" if x == math.inf else _fmt(x)


def _ratio(ours: float, paper: float) -> str:
    if not (math.isfinite(ours) and math.isfinite(paper)) or paper == 0:
        return "n/a"
    return f"{ours / paper:.3g}×"


def _label(summary: ReproduceSummary, key: str) -> str:
    """The run's label as in the figures' legends ("AFTSMC (paper gains)" next to tuned)."""
    from pinftc.plotting import run_labels  # no matplotlib at import

    exp = summary.experiments[0]
    return run_labels({k: r.result for k, r in summary.runs[exp].items()})[key]


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def _value(value: Any) -> str:
    if isinstance(value, float):
        return _fmt(value)
    if isinstance(value, list) and value and all(isinstance(v, float) for v in value):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return json.dumps(value)


def _intro(summary: ReproduceSummary) -> list[str]:
    from pinftc import __version__

    reconstructions = [k for k in summary.controllers if k in ("ref25", "ref27")]
    lines = [
        "# Reproduction of Wang & Wang, Symmetry 2025, 17(9), 1547",
        "",
        f"Written by `pinftc reproduce` (pinftc {__version__}). Experiments: "
        + ", ".join(f"`{e}`" for e in summary.experiments)
        + "; controllers: "
        + ", ".join(f"`{k}`" for k in summary.controllers)
        + f"; gains: `{summary.gains}`. The same inputs give byte-identical files "
        "(report, metrics, runs, figures and playback pages).",
        "",
    ]
    if reconstructions:
        lines += [
            "> **Reconstructions.** "
            + " and ".join(f"`{k}`" for k in reconstructions)
            + " are reconstructions of the paper's comparison controllers Refs. [25] and "
            "[27] (Interpretation 8, docs/method.md): the paper gives their manifolds and "
            "laws but neither their parameters nor a bibliography, so their gains here are "
            "pinftc's ((S14)–(S20), docs/method.md sections 4–5), not the original works'. "
            "Their numbers are not the original methods' numbers.",
            "",
        ]
    return lines


def _scenario_section(summary: ReproduceSummary) -> list[str]:
    exp0 = summary.experiments[0]
    doc = summary.scenarios[exp0].to_dict()
    fault = doc["faults"][0] if doc["faults"] else None
    lines = ["## Scenario (docs/method.md section 7)", ""]
    rows = [
        ["robot", f"`{doc['robot']['name']}` (joints {', '.join(doc['robot']['joints'])})"],
        ["plant", "planar two-link arm, point masses 10 kg and 1 kg at the tips of 1 m links"],
        ["nominal model (controller)", f"every link inertia × {doc['nominal']['inertia_scale']}"],
        ["gravity [m/s²]", _fmt(doc["robot"]["gravity"])],
        ["q(0) [rad], q̇(0) [rad/s]", f"{_value(doc['q0'])}, {_value(doc['v0'])}"],
        ["reference q_d", "[sin 2t, cos 3t] rad"],
        ["disturbance τ_d [N m]", "[2 sin πt, 4 sin πt]"],
    ]
    if fault is not None:
        rows.append(
            [
                "fault (S2–S3)",
                f"loss of effectiveness κ = {fault['kappa']} on "
                f"{'all joints' if fault['joints'] is None else fault['joints']} "
                f"from T_k = {_fmt(fault['onset'])} s, ω = 1 − exp(−ι (t − T_k))",
            ]
        )
    rows += [
        ["friction", "none" if doc["friction"] is None else json.dumps(doc["friction"])],
        ["integrator", f"{doc['integrator']} (Bogacki–Shampine), fixed step h = {doc['step']:g} s"],
        ["duration [s]", _fmt(doc["duration"])],
        ["mode", doc["mode"]["kind"]],
        ["saturation", "none" if doc["saturation"] is None else _value(doc["saturation"])],
    ]
    lines += _table(["", "value"], rows)
    lines += ["", "Experiments:", ""]

    for exp in summary.experiments:
        e = EXPERIMENTS[exp]
        figs = ", ".join(str(n) for n in e.paper_figures)
        lines.append(f"* `{exp}`: {e.title}; the paper's Figures {figs}.")
    lines.append("")
    return lines


def _controllers_section(summary: ReproduceSummary) -> list[str]:
    exp0 = summary.experiments[0]
    lines = ["## Controllers and every parameter used", ""]
    for key in summary.controllers:
        ctrl = summary.runs[exp0][key].result.controller
        flag = " — **reconstruction**" if ctrl.get("reconstruction") else ""
        lines += [f"### `{key}`: {_label(summary, key)}{flag}", ""]
        gains = ctrl.get("gains", {})
        lines += _table(["gain", "value"], [[f"`{k}`", _value(v)] for k, v in gains.items()])
        lines.append("")
    if "aftsmc" in summary.controllers:
        lines += [
            "AFTSMC with the paper's gains (Section 4): α = 0.02, β = 200, λ = 0.9, k = 10, "
            "c1 = 0.1, c2 = 0.01, ε = 1. Not given by the paper, pinftc's defaults: η = 0.5, "
            "ι_a = 1, ρ̂(0) = 0, no leakage.",
            "",
        ]
    return lines


def _interpretations(summary: ReproduceSummary) -> list[str]:
    keys = set(summary.controllers)
    aftsmc = bool(keys & {"aftsmc", "aftsmc-tuned"})
    items: list[str] = []
    if "aftsmc" in keys:
        items.append(
            "1. λ: the paper requires 1 < λ < 2 but simulates λ = 0.9. The nonsingular "
            "forms (S5–S6) are well defined for λ ∈ (0, 2); the paper's 0.9 is used."
        )
    if aftsmc:
        items += [
            "2. η: called 'a positive integer' by the paper, but the finite-time proof needs "
            "0 < η < 1 and no value is given; sig^η with η = 0.5.",
            "3. The paper's eq. 16 switches on sign(σ) while its proof uses sign(s); the "
            "proof is followed (S11).",
            "4. Remark 2 says 0 ≤ ρ̂(t) ≤ ρ̂(0), but the adaptive law only grows; the law "
            "(S12) is implemented (leakage 0).",
            "7. The signs of eq. 15 were lost in the paper's text; the equivalent control "
            "(S10) is derived from s = 0 with (S5)–(S9).",
        ]
    items.append(
        "5. The paper's C matrix is not the Christoffel one but gives the same C q̇; "
        "Pinocchio's dynamics are used (checked against the closed form to round-off)."
    )
    if "fault-rate-x10" in summary.experiments:
        items.append(
            "6. 'Failure rate increased 10 times' is read as ι × 10 (ι = 10 1/s); scaling "
            "the fault signature ten-fold would reverse the actuators."
        )
    if keys & {"ref25", "ref27"}:
        items.append(
            "8. Refs. [25] and [27]: manifolds and laws as given by the paper, parameters "
            "pinftc's (S14–S20); these are reconstructions."
        )
    items.append(
        "Also not given by the paper: the fault evolution rate of the first experiment "
        "(ι = 1 1/s here) and how Table 2's metrics are defined (ours: docs/method.md "
        "section 8, below)."
    )
    items.sort(key=lambda s: (not s[0].isdigit(), s))
    bullets = [
        f"* **Item {s.split('.', 1)[0]}.**{s.split('.', 1)[1]}" if s[0].isdigit() else f"* {s}"
        for s in items
    ]
    return ["## Interpretations that apply (docs/method.md section 9)", "", *bullets, ""]


def _table2(summary: ReproduceSummary) -> list[str]:

    lines = ["## The paper's Table 2 next to ours", ""]
    exp = "paper" if "paper" in summary.experiments else summary.experiments[0]
    metrics = summary.metrics[exp]
    compared = [k for k in ("aftsmc", "ref25", "ref27") if k in metrics]
    # the fair runs have their own table (_fair_section)
    extra = [k for k in summary.controllers if k not in compared and not k.endswith("-fair")]
    header = ["metric"]
    for key in compared:
        header += [f"paper: {_PAPER_NAMES[key]}", f"ours: `{key}`", "ours / paper"]
    header += [f"ours: `{k}`" for k in extra]
    rows = []
    for metric in TABLE2_METRICS:
        row = [_METRIC_TITLES[metric]]
        for key in compared:
            paper, ours = PAPER_TABLE2[metric][key], metrics[key].get(metric, math.nan)
            row += [f"{paper:g}", _metric(ours), _ratio(ours, paper)]  # the paper's as printed
        row += [_metric(metrics[k].get(metric, math.nan)) for k in extra]
        rows.append(row)
    lines += [
        f"Our values are from experiment `{exp}`. The paper's Table 2 is printed with the "
        "unit '(s)' on every row; the units here are ours. Steady-state errors are over the "
        "last second before the fault (docs/method.md section 8).",
        "",
        *_table(header, rows),
        "",
    ]
    return lines


_FAIR_ROWS: tuple[tuple[str, str], ...] = (
    ("score", "score (search objective) [s]"),
    ("convergence_time_e1", "convergence time e1 [s]"),
    ("convergence_time_e2", "convergence time e2 [s]"),
    ("steady_state_error_e1", "pre-fault steady-state error e1 [rad]"),
    ("post_fault_peak_e1", "post-fault peak e1 [rad]"),
    ("post_fault_steady_state_error_e1", "post-fault steady-state error e1 [rad]"),
    ("recovery_time", "recovery time after the fault [s]"),
    ("peak_u1", "peak u1 [N m]"),
    ("peak_u2", "peak u2 [N m]"),
    ("chattering_index", "chattering index [N m/s]"),
    ("control_energy", "control energy [N² m² s]"),
)
_FLOORED = {"steady_state_error_e1", "post_fault_peak_e1", "post_fault_steady_state_error_e1"}


def _verdict(cons: dict[str, float]) -> str:
    """'yes', or what the run breaks ('no: effort +12 %, not recovered')."""
    broken = []
    for name, value in cons.items():
        if value <= 0:
            continue
        if name in ("effort", "chattering"):
            broken.append(f"{name} +{100 * value:.3g} %")
        else:
            broken.append(f"not {name}")
    return "yes" if not broken else "no: " + ", ".join(broken)


def _winner(values: dict[str, float], metric: str, floor: float) -> str:
    """The controller(s) with the smallest value; errors below ``floor`` tie."""
    finite = {k: v for k, v in values.items() if math.isfinite(v)}
    if not finite:
        return "none (undefined for every controller within the budget)"
    if metric in _FLOORED:
        finite = {k: max(v, floor) for k, v in finite.items()}
    best = min(finite.values())
    tied = [k for k, v in finite.items() if v == best]
    rest = sorted((v, k) for k, v in finite.items() if v != best)
    shown = {k: values[k] for k in tied}
    text = ", ".join(f"`{k}` ({_fmt(shown[k])})" for k in tied)
    if len(tied) > 1 and metric in _FLOORED and best == floor:
        text = f"tie below the {floor:g} rad floor: " + text
    elif len(tied) > 1:
        text = "tie: " + text
    if rest:
        text += f"; next `{rest[0][1]}` ({_fmt(values[rest[0][1]])})"
    return text


def _fair_section(summary: ReproduceSummary) -> list[str]:

    record = summary.fair
    if record is None:
        return []
    names = list(record.commands)
    origin = (
        "searched in this run (`--retune`; studies in `tune/<controller>/`)"
        if record.source == "retuned"
        else "the shipped presets (`<Gains>.fair()`), produced by that search"
    )
    lines = [
        "## Fair comparison: every controller tuned by the same search under one budget",
        "",
        "The paper's comparison (Table 2 above) pits the proposed controller against two "
        "reconstructions whose gains nobody tuned. Here every controller gets the same "
        f"search: `pinftc.tune` (Optuna TPE, seed {record.seed}, {record.trials} trials per "
        "controller, on the `paper` experiment), under one budget: "
        f"{record.budget_text}. Among the gain sets within it, the search minimises the "
        "geometric mean of t_conv_e1 · max(post-fault peak |e1|, 1e-4 rad) / 1e-4 rad "
        "(1e-4 rad: one count of a 16-bit encoder; smaller errors are not told apart). "
        f"Gains: {origin}. The `fault-rate-x10` experiment is a check, not searched on.",
        "",
        "Controllers: "
        + "; ".join(f"`{n}` {CONTROLLERS[n].label}" for n in names)
        + ". To regenerate one controller's gains: "
        + "; ".join(f"`{record.commands[n]}`" for n in names[:1])
        + " (the others with their own `--controller`).",
        "",
    ]
    for exp in summary.experiments:
        metrics = summary.metrics[exp]
        cons = record.constraints.get(exp, {})
        values: dict[str, dict[str, float]] = {}
        for n in names:
            m = dict(metrics.get(n + FAIR_SUFFIX, {}))
            m["score"] = record.scores.get(exp, {}).get(n, math.nan)
            m["recovery_time"] = record.recovery.get(exp, {}).get(n, math.nan)
            values[n] = m
        rows = [["within the budget", *[_verdict(cons.get(n, {})) for n in names]]]
        rows += [
            [title, *[_fmt(values[n].get(key, math.nan)) for n in names]]
            for key, title in _FAIR_ROWS
        ]
        lines += [
            f"### `{exp}`",
            "",
            *_table(["metric", *[f"`{n}` (fair)" for n in names]], rows),
            "",
        ]
        within = [n for n in names if cons.get(n) and max(cons[n].values()) <= 0]
        if not within:
            lines += ["No controller's fair gains meet the budget in this experiment.", ""]
            continue
        outside = [n for n in names if n not in within]
        lines.append(
            "Best on each metric (smallest value; among the controllers within the budget"
            + (f", i.e. not {', '.join(f'`{n}`' for n in outside)}" if outside else "")
            + "; errors below 1e-4 rad tie):"
        )
        lines.append("")
        sole: dict[str, list[str]] = {}
        for key, title in _FAIR_ROWS:
            pick = {n: values[n].get(key, math.nan) for n in within}
            lines.append(f"* {title}: {_winner(pick, key, E1_FLOOR)}")
            best = _sole_best(pick, key, E1_FLOOR)
            if best is not None:
                sole.setdefault(best, []).append(title.rsplit(" [", 1)[0])
        if sole:
            lines += [
                "",
                "In short, alone best: "
                + "; ".join(f"`{n}` on {', '.join(sole[n])}" for n in names if n in sole)
                + (". No controller is best on every metric." if len(sole) > 1 else "."),
            ]
        lines.append("")
    return lines


def _sole_best(values: dict[str, float], metric: str, floor: float) -> str | None:
    """The one controller with the smallest value (errors floored), or None on a tie."""
    finite = {k: v for k, v in values.items() if math.isfinite(v)}
    if metric in _FLOORED:
        finite = {k: max(v, floor) for k, v in finite.items()}
    if not finite:
        return None
    best = min(finite.values())
    tied = [k for k, v in finite.items() if v == best]
    return tied[0] if len(tied) == 1 else None


def _all_metrics(summary: ReproduceSummary) -> list[str]:
    lines = ["## Every metric, every run", ""]
    for exp in summary.experiments:
        metrics = summary.metrics[exp]
        keys = list(metrics)
        names = list(next(iter(metrics.values())))
        lines += [f"### `{exp}`", ""]
        rows = [[f"`{m}`", metric_unit(m), *[_metric(metrics[k][m]) for k in keys]] for m in names]
        lines += _table(["metric", "unit", *[f"`{k}`" for k in keys]], rows)
        status = [
            f"`{k}`: {summary.runs[exp][k].result.message}"
            for k in keys
            if summary.runs[exp][k].result.status != "completed"
        ]
        if status:
            lines += ["", "Runs that stopped early: " + "; ".join(status)]
        lines.append("")
    return lines


def _peak_time(result: Result, joint: int) -> float:
    return float(result.t[int(np.argmax(np.abs(result.tau[:, joint])))])


def _scalar(value: Any) -> float:
    return float(np.max(np.asarray(value, dtype=float)))


def _sigma_reading(result: Result, t_end: float, tuned: dict[str, Any] | None) -> list[str]:
    """Why AFTSMC's e1 settles as it does: the decay of σ on the manifold s = 0 (S7, S9)."""
    sigma = result.internals.get("sigma")
    gains = result.controller.get("gains", {})
    if sigma is None or not {"alpha", "beta", "k", "c1", "c2", "eta"} <= set(gains):
        return []
    marks = [t for t in (0.0, 1.0, t_end - 1e-9) if 0.0 <= t <= float(result.t[-1])]
    at = []
    for t in marks:
        row = min(int(np.searchsorted(result.t, t)), len(sigma) - 1)
        at.append(f"{_fmt(float(np.max(np.abs(sigma[row]))))} at t = {_fmt(round(t, 3))} s")
    c2, eta = _scalar(gains["c2"]), _scalar(gains["eta"])
    slope = _scalar(gains["alpha"]) + _scalar(gains["beta"]) * _scalar(gains["k"])
    rate = c2 * (math.pi / 2) ** eta
    coeff = 1.0 / (rate * slope)
    return [
        "* **What sets AFTSMC's settling.** max_i |σ_i| (S7) is " + ", ".join(at) + ". On "
        "s = 0 (S9), σ̇ = −c1 atan σ − c2 (1 + σ²) sig^η(atan σ); while |σ| is large the "
        "c2 term dominates, σ̇ ≈ −c2 (π/2)^η σ², and σ decays only like "
        f"1/(c2 (π/2)^η t) = {_fmt(1.0 / rate)}/t, not exponentially. Near e1 = 0, "
        f"σ ≈ (α + β k) e1 = {_fmt(slope)} e1, so e1 ≈ {_fmt(coeff)}/t rad: it needs about "
        f"{_fmt(coeff / 0.01)} s to fall to 0.01 rad with these gains (c1 = "
        f"{_value(gains['c1'])}, c2 = {_value(gains['c2'])}, β = {_value(gains['beta'])}). "
        "A larger c1 (the linear term: once |σ| is small the decay is exponential at rate "
        "c1), a larger c2 or a larger α + β k shortens this." + _tuned_changes(gains, tuned),
    ]


def _tuned_changes(paper: dict[str, Any], tuned: dict[str, Any] | None) -> str:
    """' The tuned gains change ...' listing the gains that differ, or ''."""
    if not tuned:
        return ""
    names = {"alpha": "α", "beta": "β", "c1": "c1", "c2": "c2", "epsilon": "ε", "k": "k"}
    changes = [
        f"{symbol} {_value(paper[key])} → {_value(tuned[key])}"
        for key, symbol in names.items()
        if key in paper and key in tuned and paper[key] != tuned[key]
    ]
    return f" The tuned gains change {', '.join(changes)}." if changes else ""


def _reading(summary: ReproduceSummary) -> list[str]:

    exp = "paper" if "paper" in summary.experiments else summary.experiments[0]
    metrics = summary.metrics[exp]
    runs = summary.runs[exp]
    compared = [k for k in ("aftsmc", "ref25", "ref27") if k in metrics]
    lines = ["## Honest reading", ""]
    first = runs[next(iter(runs))].result
    duration = float(first.t[-1])
    if duration < 9.99 or abs(float(first.fault_onset) - 5.0) > 1e-12:
        lines += [
            f"*This run is not the paper's setting* (duration {duration:g} s, fault onset "
            f"{_fmt(first.fault_onset)} s; the paper: 10 s and 5 s), so its numbers are not "
            "comparable with Table 2.",
            "",
        ]
    if compared:
        within, total = 0, 0
        for metric in TABLE2_METRICS:
            for key in compared:
                ours, paper = metrics[key].get(metric, math.nan), PAPER_TABLE2[metric][key]
                total += 1
                if math.isfinite(ours) and paper > 0 and 0.5 <= ours / paper <= 2.0:
                    within += 1
        lines += [
            f"* **Agreement.** {within} of the {total} Table 2 entries we can compare are "
            "within a factor of two of the paper's. The others differ, some by much more; "
            "nothing was tuned to approach the paper's values.",
        ]
        ranking: list[str] = []
        agreed = 0
        for metric in TABLE2_METRICS:
            ours_values = {k: metrics[k].get(metric, math.nan) for k in compared}
            finite = {k: v for k, v in ours_values.items() if math.isfinite(v)}
            if len(finite) < 2 or len(compared) < 2:
                continue
            paper_values = PAPER_TABLE2[metric]
            if metric.startswith("peak"):
                paper_best = max(compared, key=paper_values.__getitem__)
                our_best = max(finite, key=finite.__getitem__)
            else:
                paper_best = min(compared, key=paper_values.__getitem__)
                our_best = min(finite, key=finite.__getitem__)
            word = "largest" if metric.startswith("peak") else "smallest"
            verdict = "agrees" if paper_best == our_best else "**differs**"
            agreed += paper_best == our_best
            ranking.append(
                f"* {_METRIC_TITLES[metric]}: the paper has the {word} value for "
                f"{_PAPER_NAMES[paper_best]}; we have it for `{our_best}` ({verdict})."
            )
        if ranking:
            lines.append(
                "* **Ranking.** Which controller has the extreme value of each Table 2 "
                "metric (the smallest convergence time or steady-state error, the largest "
                f"peak torque) agrees with the paper on {agreed} of {len(ranking)} metrics:"
            )
            lines += ["  " + line for line in ranking]
        lines.append("")
    if "aftsmc" in runs:
        result = runs["aftsmc"].result
        m = metrics["aftsmc"]
        t_end = min(float(result.fault_onset), float(result.t[-1]))
        bands = (0.005, 0.01, 0.02, 0.05)
        times = [convergence_time(result.t, result.e1, b, t_end) for b in bands]
        lines += [
            "* **Convergence time depends on an unstated definition.** The paper does not say "
            "which band 'converged' means. Our AFTSMC (paper gains) convergence time of e1 for "
            "bands "
            + ", ".join(
                f"{b:g} rad → " + (f"{_fmt(x)} s" if math.isfinite(x) else "never")
                for b, x in zip(bands, times, strict=True)
            )
            + f"; its pre-fault steady-state error is {_fmt(m['steady_state_error_e1'])} rad, "
            "so a band close to it makes the time jump.",
        ]
        tuned = runs[TUNED_KEY].result.controller.get("gains") if TUNED_KEY in runs else None
        lines += _sigma_reading(result, t_end, tuned)
        peaks = [
            f"u{j + 1} = {_fmt(float(np.max(np.abs(result.tau[:, j]))))} N m at "
            f"t = {_fmt(_peak_time(result, j))} s"
            for j in range(result.tau.shape[1])
        ]
        early = all(_peak_time(result, j) < 0.5 for j in range(result.tau.shape[1]))
        lines += [
            (
                "* **Peak torques come from the initial transient.** "
                if early
                else "* **Peak torques.** "
            )
            + "AFTSMC peaks: "
            + "; ".join(peaks)
            + ". The initial error is large (e1(0) = q(0) − q_d(0) = [0.5, −0.5] rad, "
            "e2(0) = −q̇_d(0) = [−2, 0] rad/s); whether the paper's peaks include t = 0, "
            "or come from a smoothed or clipped signal, is not said.",
        ]
    lines += _effort_limits(summary, exp)
    lines += _after_fault(metrics, first)
    if TUNED_KEY in metrics:
        shown = ("convergence_time_e1", "steady_state_error_e1", "peak_u1")
        lines.append(
            "* **What the method can do** (AFTSMC with the tuned gains, same law): "
            + "; ".join(
                f"{_METRIC_TITLES[m]} "
                + ", ".join(f"`{k}` {_fmt(metrics[k].get(m, math.nan))}" for k in metrics)
                for m in shown
            )
            + "."
        )
    lines += _chattering(metrics)
    lines += _windup(summary)
    lines += ["", *_likely_reasons(list(metrics), compared), ""]
    return lines


def _effort_limits(summary: ReproduceSummary, exp: str) -> list[str]:
    """Which controllers' peak torques exceed the robot's URDF effort limits."""
    scenario = summary.scenarios[exp]
    limits = np.asarray(getattr(scenario.robot, "effort_limit", []), dtype=float)
    metrics = summary.metrics[exp]
    if limits.size == 0 or not np.any(np.isfinite(limits) & (limits > 0)):
        return ["* **Effort limits.** The robot's model gives no effort limits to compare with."]
    names = list(getattr(scenario.robot, "joint_names", ())) or [
        f"joint {j + 1}" for j in range(limits.size)
    ]
    limited = [(j, float(x)) for j, x in enumerate(limits) if math.isfinite(x) and x > 0]
    stated = ", ".join(f"{_fmt(x)} N m on `{names[j]}` (u{j + 1})" for j, x in limited)
    over: list[str] = []
    within: list[str] = []
    for key, values in metrics.items():
        excess = [
            f"u{j + 1} {_fmt(values.get(f'peak_u{j + 1}', math.nan))} > {_fmt(x)}"
            for j, x in limited
            if values.get(f"peak_u{j + 1}", math.nan) > x
        ]
        (over if excess else within).append(
            f"`{key}` ({', '.join(excess)} N m)" if excess else f"`{key}`"
        )
    saturation = (
        "Saturation is off in this scenario (as in the paper), so these torques were "
        "applied as commanded; a real actuator would clip them."
        if scenario.saturation is None
        else "Saturation is on in this scenario: the applied torque was clipped; the peaks "
        "are of the commanded torque, before clipping."
    )
    verdict = (
        "Peak commanded torques above them: " + "; ".join(over) + "."
        if over
        else "No controller's peak commanded torque exceeds them."
    )
    if over and within:
        verdict += " Within them: " + ", ".join(within) + "."
    if _is_shipped_paper_arm(scenario.robot):
        head = (
            f"* **Effort limits.** The paper gives no effort limits. The shipped two-link "
            f"URDF's, {stated}, are pinftc's choice for the paper arm (docs/method.md "
            "section 7), a yardstick for the peaks rather than the paper's data."
        )
    else:
        head = f"* **Effort limits.** The robot's URDF effort limits: {stated}."
    return [f"{head} {verdict} {saturation}"]


def _is_shipped_paper_arm(robot: Any) -> bool:
    """Whether ``robot`` was built from pinftc's own two-link URDF (the paper's arm)."""
    path = getattr(robot, "urdf_path", None)
    if path is None:
        return False
    try:
        return Path(path).resolve() == (_shipped_urdf_dir() / "two_link.urdf").resolve()
    except OSError:
        return False


def _after_fault(metrics: dict[str, dict[str, float]], first: Result) -> list[str]:
    """The post-fault reading, or why there is none."""
    onset, t_final = float(first.fault_onset), float(first.t[-1])
    if not (math.isfinite(onset) and onset < t_final):
        return [
            f"* **After the fault:** no fault in this run (onset {_fmt(onset)} s, run ends "
            f"at {_fmt(t_final)} s), so the post-fault metrics are undefined (n/a)."
        ]
    parts = []
    for key, m in metrics.items():
        peak = m.get("post_fault_peak_e1", math.nan)
        peak_text = f"peak {_fmt(peak)} rad after the onset, " if math.isfinite(peak) else ""
        parts.append(
            f"`{key}` {peak_text}last second "
            f"{_fmt(m.get('post_fault_steady_state_error_e1', math.nan))} rad (before the "
            f"fault: {_fmt(m.get('steady_state_error_e1', math.nan))})"
        )
    return [
        f"* **After the fault** (from T_k = {_fmt(onset)} s; max over joints of |e1|): "
        + "; ".join(parts)
        + "."
    ]


_SWITCHING = {
    "ref25": "Ref. [25] puts sign(s) straight into the torque (S16)",
    "ref27": "Ref. [27] puts sign(s) into the acceleration command (S19)",
}
_CONTINUOUS = {
    "aftsmc": "AFTSMC integrates sign(s) (S11), so its torque is continuous",
    "aftsmc-tuned": "",  # covered by the aftsmc sentence
    "smc": "the boundary-layer SMC replaces sign(s) by sat(s/Φ) (S22), a continuous torque",
    "ctc": "computed torque (S21) has no switching term",
}


def _chattering(metrics: dict[str, dict[str, float]]) -> list[str]:
    """The chattering bullet, naming the mechanisms of the controllers that ran."""
    keys = list(metrics)
    if "chattering_index" not in metrics[keys[0]]:
        return []
    values = ", ".join(f"`{k}` {_fmt(metrics[k]['chattering_index'])} N m/s" for k in keys)
    switching = [_SWITCHING[k] for k in keys if k in _SWITCHING]
    continuous_keys = list(dict.fromkeys("aftsmc" if k == "aftsmc-tuned" else k for k in keys))
    continuous = [_CONTINUOUS[k] for k in continuous_keys if _CONTINUOUS.get(k)]
    sentences = []
    if switching:
        which = "its command switches" if len(switching) == 1 else "their commands switch"
        sentences.append(
            " and ".join(switching) + f", so {which} at the integration rate once s is near zero"
        )
    sentences += continuous
    reading = "; ".join(sentences)
    return [
        "* **Chattering** (total variation of τ per second): "
        + values
        + "."
        + (f" {reading[0].upper()}{reading[1:]}." if reading else "")
    ]


def _windup(summary: ReproduceSummary) -> list[str]:
    """With saturation on, the integral states keep integrating (no anti-windup)."""
    keys = set(summary.controllers)
    states = []
    if keys & {"aftsmc", "aftsmc-tuned"}:
        states.append("AFTSMC's u_sw (S11) and ρ̂ (S12)")
    if "ref27" in keys:
        states.append("Ref. [27]'s w (S18)")
    if not states:
        return []
    return [
        "* **Saturation and windup.** With torque saturation on (`Scenario.saturation`), "
        + " and ".join(states)
        + " keep integrating while the torque is clipped: the paper's law has no "
        "anti-windup, so these states can grow past what the unclipped loop needs and "
        "overshoot once the torque is back within its limits. The paper scenario runs "
        "without saturation."
    ]


def _likely_reasons(keys: Sequence[str], compared: Sequence[str]) -> list[str]:
    """Why our numbers differ from Table 2, for the controllers that ran."""
    if not compared:
        return [
            "None of the paper's three controllers (`aftsmc`, `ref25`, `ref27`) ran, so "
            "nothing here compares with Table 2."
        ]
    reasons = []
    refs = [k for k in ("ref25", "ref27") if k in keys]
    if refs:
        names = " and ".join(_PAPER_NAMES[k] for k in refs)
        reasons.append(
            f"{names} {'is a reconstruction' if len(refs) == 1 else 'are reconstructions'} "
            "with parameters the paper does not give (it says they were 'set according to "
            "the original works'); different gains give different convergence times, "
            "errors and peaks."
        )
    reasons.append(
        "Table 2's metrics are not defined in the paper: the convergence band, the "
        "steady-state window and statistic (max or RMS), and whether peaks include the "
        "t = 0 transient. Ours are stated below (docs/method.md section 8)."
    )
    if "aftsmc" in keys:
        reasons += [
            "AFTSMC values the paper does not give (η, ι_a, ρ̂(0)) and the fault rate of the "
            "first experiment are pinftc's defaults; the paper's text lost the signs of its "
            "control law (eq. 15), which pinftc re-derives (S10).",
            "The paper's gains violate its own condition 1 < λ < 2 (λ = 0.9), so its "
            "convergence guarantees do not cover the simulated case.",
        ]
    return [
        "Likely reasons for the differences:",
        "",
        *[f"{i}. {text}" for i, text in enumerate(reasons, start=1)],
    ]


def _change(values: list[float]) -> str:
    """'better'/'worse'/'same' of the tuned run (last) against the paper's gains (first)."""
    if len(values) < 2 or not all(math.isfinite(v) for v in values):
        return "n/a"
    paper, tuned = values[0], values[-1]
    if tuned == paper:
        return "same"
    ratio = f" ({_ratio(tuned, paper)})" if paper != 0 else ""
    return ("better" if tuned < paper else "**worse**") + ratio


def _tuned_section(summary: ReproduceSummary) -> list[str]:

    if TUNED_KEY not in summary.controllers:
        return []
    doc = (inspect.getdoc(AFTSMCGains.tuned) or "").replace("``", "`")
    doc = doc.replace(":meth:`paper`", "`AFTSMCGains.paper()`")
    doc = doc.replace(":meth:`fair`", "`AFTSMCGains.fair()`")
    lines = ["## Tuned AFTSMC gains next to the paper's", "", doc, ""]
    keys = [k for k in ("aftsmc", TUNED_KEY) if k in summary.controllers]
    for exp in summary.experiments:
        metrics = summary.metrics[exp]
        names = [*TABLE2_METRICS, *(m for m in metrics[keys[0]] if m not in TABLE2_METRICS)]
        rows = []
        for m in names:
            values = [metrics[k].get(m, math.nan) for k in keys]
            rows.append([f"`{m}`", metric_unit(m), *[_metric(v) for v in values], _change(values)])
        lines += [
            f"Experiment `{exp}`, every metric (lower is better for all of them):",
            "",
            *_table(["metric", "unit", *[f"`{k}`" for k in keys], "tuned vs paper"], rows),
            "",
        ]
    return lines


def _yes_no(x: float) -> str:
    return "n/a" if not math.isfinite(x) else ("yes" if x else "no")


def _detection_rows(summary: ReproduceSummary, exp: str) -> list[list[str]]:
    rows = []
    for key, record in summary.runs[exp].items():
        det, m = record.result.detection, summary.metrics[exp][key]
        if not det:
            rows.append([f"`{key}`", "no detector", "", "", "", "", ""])
            continue
        delay = m.get("detection_delay", math.nan)
        rows.append(
            [
                f"`{key}`",
                _fmt(record.result.detected_at),
                "never" if delay == math.inf else _fmt(delay),
                _yes_no(m.get("false_alarm", math.nan)),
                ", ".join(f"`{j}`" for j in record.result.isolated_joints) or "none",
                _yes_no(m.get("isolation_correct", math.nan)),
                _value([float(x) for x in det.get("threshold_used", [])]),
            ]
        )
    return rows


def _feasibility_lines(summary: ReproduceSummary, exp: str) -> list[str]:

    first = next(iter(summary.runs[exp].values())).result
    check = first.feasibility
    if not check:
        return ["Feasibility (S26): not computed for this run."]
    if check.get("feasible") is None:  # a fault the check cannot evaluate in advance
        reasons = "; ".join(check.get("unchecked") or ["unknown"])
        return [f"Feasibility of the run as simulated (S26): **not checked**: {reasons}.", ""]
    verdict = "**feasible**" if check["feasible"] else "**infeasible**"
    if check["worst_margin"] is None:
        lines = [
            f"Feasibility of the run as simulated (S26): {verdict}, with no effort limits "
            "(saturation off) and no overriding fault there is no limit to fall short of.",
            "",
        ]
    else:
        names = list(check["margin"])
        rows = [
            [f"`{j}`", _fmt(check["margin"][j]), _fmt(check["margin_percent"][j])] for j in names
        ]
        lines = [
            f"Feasibility of the run as simulated (S26): {verdict}; worst joint "
            f"`{check['worst_joint']}` at t = {_fmt(check['worst_time'])} s, margin "
            f"{_fmt(check['worst_margin'])} N m ({_fmt(check['worst_margin_percent'])} % of "
            "its limit). Per joint, the smallest margin μ_i over the run:",
            "",
            *_table(["joint", "margin [N m]", "margin [%]"], rows),
            "",
        ]
    scenario = summary.scenarios[exp]
    efforts = np.asarray(getattr(scenario.robot, "effort_limit", []), dtype=float)
    if scenario.saturation is None and efforts.size and np.all(np.isfinite(efforts)):
        import dataclasses

        urdf = feasibility(dataclasses.replace(scenario, saturation="urdf"))
        per_joint = ", ".join(
            f"`{j}` {_fmt(float(m))} N m ({_fmt(float(p))} %)"
            for j, m, p in zip(urdf.joint_names, urdf.margin, urdf.margin_percent, strict=True)
        )
        lines += [
            "Had the actuators been clipped at the URDF effort limits (same reference, fault and "
            "disturbance bound), the check gives: "
            f"{_feasibility_verdict(urdf.feasible)}, "
            f"worst joint `{urdf.worst_joint}` at t = {_fmt(urdf.worst_at)} s; margins "
            f"{per_joint}.",
            "",
        ]
    return lines


def _feasibility_verdict(feasible: bool | None) -> str:
    if feasible is None:
        return "not checked (a fault it cannot evaluate in advance)"
    return "feasible" if feasible else "INFEASIBLE"


def _isolation_note(summary: ReproduceSummary, exp: str) -> list[str]:
    """Why isolation is partial or detection never came, where it happened."""
    partial, never = [], []
    for key, record in summary.runs[exp].items():
        det = record.result.detection
        faulty, isolated = set(det.get("faulty_joints", ())), set(record.result.isolated_joints)
        if det and faulty and det.get("first_after_onset") is None:
            result = record.result
            after = result.t >= float(det["onset"])
            peak = np.abs(np.asarray(result.residual)[after]).max(axis=0) if after.any() else []
            never.append(
                f"`{key}` (largest |r_i| after the onset {_value([float(x) for x in peak])} N m "
                f"against thresholds {_value([float(x) for x in det['threshold_used']])} N m)"
            )
        elif det and isolated and isolated < faulty:
            partial.append(f"`{key}`")
    notes = []
    if partial:
        notes.append(
            "For " + ", ".join(partial) + " the fault acts on more joints than were isolated: "
            "isolation is taken at the first detection, when the ramped fault ω(t) (S3) has "
            "pushed only the listed joints' residuals over their thresholds, so it counts as "
            "not correct."
        )
    if never:
        notes.append(
            "Never detected: "
            + "; ".join(never)
            + ". The threshold scales with the fault-free residual, which carries all the "
            "nominal model does not explain (model error, disturbance, a fast-switching "
            "command), and this fault's torque deficit stays below it."
        )
    return [" ".join(notes), ""] if notes else []


def _detection_section(summary: ReproduceSummary) -> list[str]:
    """Fault detection (S25) and the feasibility check (S26) of every experiment."""
    lines = ["## Fault detection and feasibility ((S25), (S26), docs/method.md section 10)", ""]
    first = summary.runs[summary.experiments[0]][summary.controllers[0]].result
    det = first.detection
    if det:
        gain = (
            _value(det["gain"])
            if not isinstance(det["gain"], list)
            else _value([float(x) for x in det["gain"]])
        )
        rule = (
            f"threshold `auto`: {_fmt(det['multiple'])} × the largest |r_i| of a fault-free "
            "run of the same scenario and controller, from the end of its initial transient "
            "(its convergence time of e1, else 1 s), at least 1e-6 N m"
            if det["threshold"] == "auto"
            else f"threshold {_value(det['threshold'])} N m, armed from "
            f"t = {_fmt(det['armed_from'])} s"
        )
        lines += [
            "The paper's controllers are passive: they never say which actuator failed, or "
            "when. Every run here carries the generalized-momentum observer (S25) on the "
            f"nominal model (k_O = {gain} 1/s; {rule}; a detection is {det['dwell']} "
            "consecutive samples over it). pinftc enables it for the reproduction because a "
            "reviewer of a fault-tolerance paper asks whether the fault is visible at all and "
            "how soon, and whether anything fires before it; the observer only reads the "
            "logged measured state and the command sent, never feeds back, so every "
            "tracking metric above is what it would be without it. Detection delay is from "
            "the fault onset; false alarm: a detection before the onset; isolation correct: "
            "the joints isolated at the first detection after the onset are exactly the "
            "faulty ones.",
            "",
        ]
    else:
        lines += ["No detector was configured for these runs.", ""]
    for exp in summary.experiments:
        lines += [f"### `{exp}`", ""]
        if det:
            lines += _table(
                [
                    "run",
                    "detected at [s]",
                    "detection delay [s]",
                    "false alarm",
                    "isolated joints",
                    "isolation correct",
                    "threshold [N m]",
                ],
                _detection_rows(summary, exp),
            )
            lines.append("")
            lines += _isolation_note(summary, exp)
        lines += _feasibility_lines(summary, exp)
    return lines


def _figures(summary: ReproduceSummary) -> list[str]:

    lines = ["## Figures", ""]
    if not summary.figures:
        return [*lines, "No figures were drawn.", ""]
    for path in summary.figures:
        name = path.rsplit("/", 1)[-1].removesuffix(".png")
        if "-residual-" in name:  # the detector's residual of one run (S25)
            exp, key = name.split("-residual-", 1)
            caption = f"`{exp}`, `{key}`: detector residual |r_i| with its threshold (S25)"
            lines += [f"![{caption}]({path})", "", f"*{caption}.*", ""]
            continue
        exp, kind = name.rsplit("-", 1)
        figs = EXPERIMENTS[exp].paper_figures if exp in EXPERIMENTS else None
        number = ""
        if figs is not None and kind in _FIGURE_CAPTIONS:
            number = f" (the paper's Figure {figs[list(_FIGURE_CAPTIONS).index(kind)]})"
        caption = f"`{exp}`: {_FIGURE_CAPTIONS.get(kind, kind)}{number}"
        lines += [f"![{caption}]({path})", "", f"*{caption}.*", ""]
    return lines


def _viewer(summary: ReproduceSummary) -> list[str]:
    lines = ["## 3-D playback", ""]
    if summary.viewer_files:
        lines += ["Self-contained pages (open from disk):", ""]
        lines += [f"* [{p}]({p})" for p in summary.viewer_files]
    else:
        lines.append(f"Recorded playback: {summary.viewer_note or 'none'}.")
    return [*lines, ""]


def _definitions(summary: ReproduceSummary) -> list[str]:
    exp0 = summary.experiments[0]
    params = summary.scenarios[exp0].metrics
    lines = [
        "## Metric definitions (docs/method.md section 8)",
        "",
        f"Parameters: band_e1 = {params.band_e1:g} rad, band_e2 = {params.band_e2:g} rad/s, "
        f"window = {params.window:g} s. NaN (n/a, `null` in metrics.json) means undefined: "
        "never converged, an empty window, or (post-fault metrics) no fault in the run; "
        'inf ("never", `"inf"` in metrics.json) is a detection delay of a fault never '
        "detected.",
        "",
    ]
    lines += [f"* `{k}`: {v}" for k, v in METRIC_DEFINITIONS.items()]
    return [*lines, ""]


def _files(summary: ReproduceSummary) -> list[str]:
    return [
        "## Files",
        "",
        "* `metrics.json`: `{experiment: {controller: {metric: value}}}` (NaN as null, inf "
        'as "inf"; `pinftc.metrics.metrics_from_json` reads it back)',
        "* `scenario.json`: the resolved scenarios and every controller's gains",
        "* `versions.json`: package versions",
        "* `runs/<experiment>/<controller>.npz`: arrays t, q, v, a, q_ref, v_ref, a_ref, tau "
        "(commanded), tau_applied, saturated, e1, e2, q_measured, v_measured, residual and "
        "kappa_hat (the detector's, S25), controller_state, internal_*",
        "* `runs/<experiment>/<controller>.json`: metrics with definitions, scenario, gains",
        "* `figures/*.png`, `viewer/*.html`",
        "",
    ]


def render_report(summary: ReproduceSummary) -> str:
    """The full ``report.md`` text for a reproduction (deterministic)."""
    parts = [
        _intro(summary),
        _reading(summary),
        _table2(summary),
        _fair_section(summary),
        _tuned_section(summary),
        _detection_section(summary),
        _scenario_section(summary),
        _controllers_section(summary),
        _interpretations(summary),
        _all_metrics(summary),
        _figures(summary),
        _viewer(summary),
        _definitions(summary),
        _files(summary),
    ]
    return "\n".join(line for part in parts for line in part).rstrip() + "\n"
