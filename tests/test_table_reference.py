"""Reference trajectories from sampled positions (issue 23, point 11): TableReference.

Checked against closed forms: a clamped cubic spline reproduces any cubic polynomial given
its end velocities; the natural spline through (0, 0), (1, 1), (2, 0) has M_1 = −3; the
extremes of a cubic are at the roots of its derivative.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.errors import ParameterError, ScenarioError
from pinftc.reference import TableReference


def _cubic(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p(t) = 0.3 − 0.5 t + 0.8 t² − 0.2 t³ and its two derivatives."""
    return (
        0.3 - 0.5 * t + 0.8 * t**2 - 0.2 * t**3,
        -0.5 + 1.6 * t - 0.6 * t**2,
        1.6 - 1.2 * t,
    )


KNOTS = np.array([0.0, 0.3, 0.7, 1.5, 2.2, 3.0])  # uneven on purpose


def _cubic_table() -> TableReference:
    p, dp, _ = _cubic(KNOTS)
    # joint 2 is −2 p + 1: the spline is linear in the data
    return TableReference(
        KNOTS,
        np.c_[p, 1 - 2 * p],
        start_velocity=[dp[0], -2 * dp[0]],
        end_velocity=[dp[-1], -2 * dp[-1]],
    )


def test_a_clamped_spline_reproduces_a_cubic_exactly() -> None:
    ref = _cubic_table()
    grid = np.linspace(0.0, 3.0, 2001)
    q, v, a = ref.sample(grid)
    p, dp, ddp = _cubic(grid)
    for got, want in ((q, p), (v, dp), (a, ddp)):
        np.testing.assert_allclose(got[:, 0], want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(got[:, 1], -2 * want + (1 if want is p else 0), atol=1e-12)
    # the call form gives the same numbers as the grid form
    for t in (0.0, 0.31, 1.5, 2.99, 3.0):
        single = ref(t)
        k = int(np.argmin(np.abs(grid - t)))
        if grid[k] == t:
            for s, g in zip(single, (q[k], v[k], a[k]), strict=True):
                np.testing.assert_allclose(s, g, atol=1e-13)
        np.testing.assert_allclose(single[0][0], _cubic(np.array(t))[0], atol=1e-12)


def test_the_natural_spline_matches_its_closed_form() -> None:
    # y = (0, 1, 0) at t = (0, 1, 2), M_0 = M_2 = 0: (h/6) M_0 + (2h/3) M_1 + (h/6) M_2 = −2,
    # so M_1 = −3 and on [0, 1] S(t) = t − (t³ − t)/2.
    ref = TableReference([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], start_velocity=None, end_velocity=None)
    q, v, a = ref.sample([0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(q[:, 0], [0.0, 0.6875, 1.0, 0.6875, 0.0], atol=1e-15)
    np.testing.assert_allclose(v[:, 0], [1.5, 1.125, 0.0, -1.125, -1.5], atol=1e-15)
    np.testing.assert_allclose(a[:, 0], [0.0, -1.5, -3.0, -1.5, 0.0], atol=1e-15)


def test_velocity_and_acceleration_are_continuous_at_the_knots(rng: np.random.Generator) -> None:
    times = np.cumsum(rng.uniform(0.05, 0.4, 12))
    ref = TableReference(times, rng.normal(size=(12, 3)), start_velocity=0.4, end_velocity=None)
    q, _, _ = ref.sample(times)
    np.testing.assert_allclose(q, ref.positions, atol=1e-13)  # it interpolates
    # Each piece is a cubic: q̇_d (quadratic) and q̈_d (linear) at a knot are exactly the
    # extrapolations of their values at 3 (2) points inside either neighbouring piece.
    eps, inner = 1e-3, times[1:-1]  # eps below every gap: the points stay in one piece

    def at(offsets: list[float]) -> list[tuple[np.ndarray, np.ndarray]]:
        return [ref.sample(inner + o)[1:] for o in offsets]

    (v1, a1), (v2, a2), (v3, _) = at([-eps, -2 * eps, -3 * eps])
    (w1, b1), (w2, b2), (w3, _) = at([eps, 2 * eps, 3 * eps])
    v_left, v_right = 3 * v1 - 3 * v2 + v3, 3 * w1 - 3 * w2 + w3
    a_left, a_right = 2 * a1 - a2, 2 * b1 - b2
    np.testing.assert_allclose(v_left, v_right, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a_left, a_right, rtol=0, atol=1e-8)
    # and those limits are the values at the knots
    _, v_knot, a_knot = ref.sample(inner)
    np.testing.assert_allclose(v_knot, v_right, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a_knot, a_right, rtol=0, atol=1e-8)
    # the end conditions: clamped start velocity, natural end
    _, v0, _ = ref(times[0])
    _, _, a_end = ref(times[-1])
    np.testing.assert_allclose(v0, 0.4, atol=1e-12)
    np.testing.assert_allclose(a_end, 0.0, atol=1e-9)


def test_outside_the_table_the_end_positions_are_held_at_rest() -> None:
    ref = TableReference([1.0, 2.0], [[0.1, 0.2], [0.3, -0.4]])
    for t, want in ((0.0, [0.1, 0.2]), (0.99, [0.1, 0.2]), (2.5, [0.3, -0.4])):
        q, v, a = ref(t)
        assert q.tolist() == want and v.tolist() == [0.0, 0.0] and a.tolist() == [0.0, 0.0]


def test_extremes_are_exact_for_a_cubic() -> None:
    ext = _cubic_table().extremes()
    # p'(t) = 0 at t = (1.6 ∓ sqrt(1.6² − 4·0.6·0.5)) / 1.2
    roots = (1.6 - math.sqrt(1.36)) / 1.2, (1.6 + math.sqrt(1.36)) / 1.2
    p, dp, _ = _cubic(np.array(roots))
    assert ext["t_q_min"][0] == pytest.approx(roots[0], abs=1e-12)
    assert ext["q_min"][0] == pytest.approx(p[0], abs=1e-14)
    assert ext["t_q_max"][0] == pytest.approx(roots[1], abs=1e-12)
    assert ext["q_max"][0] == pytest.approx(p[1], abs=1e-14)
    # max |p'| on [0, 3]: |p'(3)| = 1.1 (the vertex gives 0.5667)
    assert ext["v_max"][0] == pytest.approx(1.1, abs=1e-13) and ext["t_v_max"][0] == 3.0
    # joint 2 = 1 − 2 p: its minimum is at p's maximum
    assert ext["q_min"][1] == pytest.approx(1 - 2 * p[1], abs=1e-13)
    assert ext["v_max"][1] == pytest.approx(2.2, abs=1e-13)


def test_bad_tables_are_refused_with_the_value() -> None:
    with pytest.raises(ParameterError, match=r"times\[2\] must be > times\[1\] = 1"):
        TableReference([0.0, 1.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(ParameterError, match="at least two"):
        TableReference([0.0], [1.0])
    with pytest.raises(ParameterError, match=r"shape \(3, n\)"):
        TableReference([0.0, 1.0, 2.0], [[0.0, 1.0]])
    with pytest.raises(ParameterError, match=r"positions\[1\]\[0\] must be finite"):
        TableReference([0.0, 1.0], [0.0, math.nan])
    with pytest.raises(ParameterError, match="start_velocity"):
        TableReference([0.0, 1.0], [[0.0, 0.0], [1.0, 1.0]], start_velocity=[1.0, 2.0, 3.0])


def test_csv_with_a_header_is_put_in_the_arms_joint_order(tmp_path: Path) -> None:
    path = tmp_path / "traj.csv"
    path.write_text("# from the lab\ntime,joint2,joint1\n0,5,1\n\n1,6,2\n2,4,3\n")
    ref = TableReference.from_file(path, joint_names=["joint1", "joint2"])
    assert ref.positions.tolist() == [[1.0, 5.0], [2.0, 6.0], [3.0, 4.0]]
    assert ref.times.tolist() == [0.0, 1.0, 2.0] and ref.label == "traj.csv"
    path.write_text("0,1\n1,x\n")
    with pytest.raises(ParameterError, match=r"line 2, column 2 must be a number, got 'x'"):
        TableReference.from_file(path)
    path.write_text("t,joint1,elbow\n0,1,1\n1,2,2\n")
    with pytest.raises(ParameterError, match="header must be the time, then the joints"):
        TableReference.from_file(path, joint_names=["joint1", "joint2"])
    path.write_text("0,1\n1,2\n")
    with pytest.raises(ParameterError, match="2 joint columns after the time"):
        TableReference.from_file(path, joint_names=["joint1", "joint2"])


def test_npz_is_read_without_pickle(tmp_path: Path) -> None:
    good = tmp_path / "traj.npz"
    np.savez(good, t=np.array([0.0, 1.0]), q=np.array([[0.0, 1.0], [1.0, 0.0]]))
    ref = TableReference.from_file(good)
    assert ref.n == 2 and ref.positions.tolist() == [[0.0, 1.0], [1.0, 0.0]]
    evil = tmp_path / "evil.npz"
    np.savez(evil, t=np.array([0.0, 1.0]), q=np.array([{"a": 1}, {"b": 2}], dtype=object))
    with pytest.raises(ParameterError, match="readable .npz"):
        TableReference.from_file(evil)
    np.savez(evil, time=np.array([0.0, 1.0]))
    with pytest.raises(ParameterError, match="arrays 't' \\(K,\\) and 'q'"):
        TableReference.from_file(evil)
    with pytest.raises(ParameterError, match="a .csv or .npz file"):
        TableReference.from_file(tmp_path / "traj.txt")


# --------------------------------------------------------------------------- scenario files
SCENARIO = """\
duration = 0.2
[robot]
name = "two_link"
[reference]
kind = "table"
file = "{file}"
"""


def _write_table(path: Path, scale: float = 1.0) -> None:
    path.write_text(
        "t,joint1,joint2\n"
        + "\n".join(f"{t:g},{scale * 0.1 * t:g},{0.5 - scale * 0.2 * t:g}" for t in (0, 0.1, 0.2))
        + "\n"
    )


def test_a_scenario_file_reads_a_table_relative_to_itself_and_runs(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    _write_table(tmp_path / "data" / "traj.csv")
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(file="data/traj.csv"))
    sf = pinftc.load_scenario_file(path)
    ref = sf.scenario.reference
    assert isinstance(ref, TableReference)
    assert ref.positions.tolist() == [[0.0, 0.5], [0.01, 0.48], [0.02, 0.46]]
    assert sf.scenario.q0.tolist() == [0.0, 0.5]  # starts on q_d(0), the first row exactly
    result = pinftc.simulate(sf.scenario, "aftsmc")
    np.testing.assert_allclose(result.q_ref, ref.sample(result.t)[0], atol=0)
    # the saved scenario holds the samples: rebuilt without reading the file
    (tmp_path / "data" / "traj.csv").unlink()
    doc = json.loads(json.dumps(sf.scenario.to_dict(), allow_nan=False))
    again = pinftc.Scenario.from_dict(doc)
    assert again.reference.to_dict() == ref.to_dict()
    np.testing.assert_array_equal(pinftc.simulate(again, "aftsmc").q, result.q)


def test_a_table_outside_the_scenario_files_folder_needs_a_grant(tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    _write_table(elsewhere / "traj.csv")
    folder = tmp_path / "sent"
    folder.mkdir()
    path = folder / "s.toml"
    path.write_text(SCENARIO.format(file="../elsewhere/traj.csv"))
    with pytest.raises(ScenarioError) as info:
        pinftc.load_scenario_file(path)
    (problem,) = info.value.problems
    assert problem.startswith("reference.file = '../elsewhere/traj.csv' resolves to")
    assert "outside the scenario file's folder" in problem and "--package-dir DIR" in problem
    # your own grant opens it
    sf = pinftc.load_scenario_file(path, package_dirs=[elsewhere])
    assert isinstance(sf.scenario.reference, TableReference)


def test_a_table_over_the_arms_limits_is_refused(tmp_path: Path) -> None:
    # two_link: |q| <= 2π, |q̇| <= 50 rad/s (its URDF)
    (tmp_path / "fast.csv").write_text("t,joint1,joint2\n0,0,0\n0.1,6,0\n0.2,0,0\n")
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(file="fast.csv"))
    with pytest.raises(ScenarioError) as info:
        pinftc.load_scenario_file(path)
    text = "\n".join(info.value.problems)
    assert "|q̇_d| of joint 'joint1' reaches" in text and "over its velocity limit 50" in text
    (tmp_path / "far.csv").write_text("t,joint1,joint2\n0,0,0\n1,7,0\n2,7,0\n")
    path.write_text(SCENARIO.format(file="far.csv"))
    with pytest.raises(ScenarioError, match=r"q_d of joint 'joint1' reaches 7\.\d* at t = .*"
                       r"outside its limits \[-6.28319, 6.28319\]"):  # fmt: skip
        pinftc.load_scenario_file(path)


def test_table_keys_are_checked(tmp_path: Path) -> None:
    _write_table(tmp_path / "traj.csv")
    path = tmp_path / "s.toml"
    path.write_text(
        SCENARIO.format(file="traj.csv") + 'boundary = "natural"\nstart_velocity = 1.0\n'
    )
    with pytest.raises(ScenarioError, match="start_velocity is only used with boundary"):
        pinftc.load_scenario_file(path)
    path.write_text(SCENARIO.format(file="missing.csv"))
    with pytest.raises(ScenarioError, match="missing.csv' does not exist"):
        pinftc.load_scenario_file(path)
    path.write_text(SCENARIO.format(file="traj.csv") + "end_velocity = [0.1, 0.2]\n")
    ref = pinftc.load_scenario_file(path).scenario.reference
    assert isinstance(ref, TableReference)
    np.testing.assert_allclose(ref(0.2)[1], [0.1, 0.2], atol=1e-12)  # clamped end velocity
    assert ref(0.25)[1].tolist() == [0.0, 0.0]  # held after the end


def test_a_campaign_runs_a_table_reference(tmp_path: Path) -> None:
    from pinftc.campaign import Campaign

    _write_table(tmp_path / "traj.csv")
    (tmp_path / "base.toml").write_text(SCENARIO.format(file="traj.csv"))
    (tmp_path / "c.toml").write_text(
        'name = "table"\nbase = "base.toml"\n[axes]\n"fault.kappa" = [0.1, 0.3]\n'
    )
    runs = Campaign.from_file(tmp_path / "c.toml").runs()
    assert len(runs) == 2
    for run in runs:
        assert run.scenario["reference"]["kind"] == "table"
        result = run.simulate()
        assert result.status == "completed"
        assert result.q_ref[0].tolist() == [0.0, 0.5]
