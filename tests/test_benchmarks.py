"""The benchmark scripts' building blocks still run against the package (nothing is timed).

Benchmarks are run by hand on a quiet machine, so an API change that breaks one would
otherwise go unnoticed until then. Each script's pieces run here at toy sizes; the
yardstick check is a real one: pinftc's computed torque and the script's hand-written
Pinocchio + NumPy BS3 loop (an independent implementation) agree to round-off.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

import pinftc
from pinftc.campaign import Campaign, CampaignResult, SerialExecutor

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", BENCHMARKS / f"{name}.py")
    if spec is None or spec.loader is None:
        raise ImportError(name)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def bench_simulation() -> ModuleType:
    return _load("bench_simulation")


@pytest.mark.parametrize("arm", ["two_link", "panda"])
def test_simulation_bench_yardstick_agrees_with_pinftc(bench_simulation, arm) -> None:
    scenario = bench_simulation.scenarios()[arm]
    assert bench_simulation.yardstick_agreement(scenario) < 1e-12


def test_simulation_bench_evaluations_run(bench_simulation) -> None:
    scenario = bench_simulation.panda_scenario()
    for measure in (bench_simulation.aftsmc_api_eval_us, bench_simulation.aftsmc_loop_eval_us):
        assert 0 < measure(scenario, 20, 1) < math.inf


def test_batch_bench_pieces_run(tmp_path: Path) -> None:
    bench = _load("bench_batch")
    panda = pinftc.load_robot("panda")
    scenarios = [bench.scenario_for(panda, i, 0.02) for i in range(3)]
    results = pinftc.simulate_batch(scenarios, threads=2)
    assert [r.status for r in results] == ["completed"] * 3
    assert 0 < bench.floor_us(panda.model, 4, 1, 2, 1) < math.inf
    assert [r.status for r in bench.batch_of(scenarios, 1, "ctc")] == ["completed"] * 3
    bench.reserve(2**20)
    rounds = iter([3.0, 1.0, 2.0, 5.0, 4.0, 6.0])
    # one of each per round: a, b, a, b, a, b
    assert bench.interleaved({"a": rounds.__next__, "b": rounds.__next__}, 3) == {
        "a": 2.0,
        "b": 1.0,
    }
    chain = pinftc.load_robot(str(bench.chain_urdf(tmp_path / "chain.urdf", n=20)))
    assert chain.nv == 20


def test_campaign_bench_resolves_to_the_plain_loop(tmp_path: Path) -> None:
    bench = _load("bench_campaign")
    doc = bench.campaign_doc(3, 0.2)
    bench.check_same_runs(Campaign.from_dict(doc), 0.2)  # SystemExit if they differ
    seconds = bench.timed_campaign(doc, SerialExecutor(), str(tmp_path / "c"))
    assert seconds > 0 and len(CampaignResult.load(tmp_path / "c").table) == 3
    _, loop_metrics = bench.plain_loop(Campaign.from_dict(doc), 0.2)
    stored = CampaignResult.load(tmp_path / "c")
    keys = [run.key for run in Campaign.from_dict(doc).runs()]
    for key, metrics in zip(keys, loop_metrics, strict=True):
        for name, value in metrics.items():
            got = stored.rows[key]["metrics"][name]
            if value is None or (isinstance(value, float) and math.isnan(value)):
                assert got is None or math.isnan(got), name
            else:
                np.testing.assert_allclose(got, value, rtol=1e-12, err_msg=name)


def test_plants_bench_scenarios_build() -> None:
    bench = _load("bench_plants")
    for scenario, controller in bench.scenarios().values():
        assert scenario.mode is not None and controller.n == scenario.robot.nv


def test_compiled_bench_pieces_run() -> None:
    """bench_compiled's pieces at toy sizes: every law and fault kind, the campaign's runs."""
    bench = _load("bench_compiled")
    base = bench.panda_scenario(0.02)
    assert set(bench.best_of({c: (base, c) for c in bench.CONTROLLERS}, 1)) == set(
        bench.CONTROLLERS
    )
    variants = bench.fault_variants(base)
    assert len(variants) == 5
    for scenario in variants.values():  # every variant is on the compiled engine
        assert pinftc.batch_compatible(scenario, "aftsmc").compatible
    runs = bench.campaign_runs(45)
    assert len(runs) == 2
    short = [dataclasses.replace(r, scenario={**r.scenario, "duration": 0.02}) for r in runs]
    compiled, generic = bench.campaign_side_by_side(short)
    assert compiled > 0 and generic > 0


def test_digital_bench_pieces_run() -> None:
    bench = _load("bench_digital")
    ctrls = bench.controllers("two_link", "aftsmc")
    times = bench.side_by_side(ctrls, bench.CHUNK)
    assert {name: t.shape for name, t in times.items()} == {
        "generic": (bench.CHUNK,),
        "compiled": (bench.CHUNK,),
    }
    assert all(np.all(t > 0) for t in times.values())
    assert ctrls["generic"].steps == ctrls["compiled"].steps == bench.CHUNK
    assert 0 <= bench.peak_memory(ctrls["compiled"], 50) < 2**20
