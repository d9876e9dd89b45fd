"""The README tells the truth: its set-up commands match .ci/run and its Python snippets run."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pinftc

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README, flags=re.S)


def test_first_lines_give_the_two_set_up_commands() -> None:
    bash_blocks = re.findall(r"```bash\n(.*?)```", README, flags=re.S)
    assert "pinftc reproduce" in bash_blocks[0]
    assert "pip install" in bash_blocks[0]
    assert "pytest" in bash_blocks[1] and '".[test]"' in bash_blocks[1]


def test_ci_runs_the_readme_test_command() -> None:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    test_command = re.findall(r"```bash\n(.*?)```", README, flags=re.S)[1].strip()
    pip_and_pytest = test_command.split("&&", 2)[-1].strip()  # after the apt part
    assert pip_and_pytest in ci


def _written_files(code: str) -> dict[str, list[str]]:
    """Files a block writes, by the variable they come from: ``x.save("a")`` -> a.npz, a.json;
    ``record_html(x, "b.html")`` -> b.html."""
    written: dict[str, list[str]] = {}
    for owner, stem in re.findall(r"(\w+)\.save\(\s*\"([^\"]+)\"", code):
        written.setdefault(owner, []).extend([f"{stem}.npz", f"{stem}.json"])
    for owner, name in re.findall(r"record_html\(\s*(\w+)\s*,\s*\"([^\"]+)\"", code):
        written.setdefault(owner, []).append(name)
    return written


@pytest.mark.parametrize("index", range(len(_python_blocks())))
def test_python_snippet_runs(index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each block runs, and what it builds is what it says: every Result it names completed
    its full duration, every file it writes exists (a saved result loads back equal), every
    scenario file it loads is the named one, every DigitalController it names has run."""
    monkeypatch.chdir(tmp_path)  # snippets may write files
    code = _python_blocks()[index]
    namespace: dict[str, Any] = {"__name__": "__readme__"}
    exec(compile(code, f"README.md python block {index}", "exec"), namespace)

    checked = 0
    if re.search(r"^result\s*=", code, flags=re.M):
        assert isinstance(namespace["result"], pinftc.Result)
    results = {k: v for k, v in namespace.items() if isinstance(v, pinftc.Result)}
    for name, result in results.items():
        assert result.status == "completed", (name, result.status)
        assert result.t[-1] == pytest.approx(result.scenario["duration"]), name
        checked += 1
    for owner, names in _written_files(code).items():
        for file_name in names:
            assert (tmp_path / file_name).is_file(), file_name
            assert (tmp_path / file_name).stat().st_size > 0, file_name
            if file_name.endswith(".npz"):
                loaded = pinftc.Result.load(tmp_path / file_name)
                np.testing.assert_array_equal(loaded.t, namespace[owner].t)
                np.testing.assert_array_equal(loaded.q, namespace[owner].q)
            if file_name.endswith(".html"):
                assert "<html" in (tmp_path / file_name).read_text(encoding="utf-8").lower()
            checked += 1
    for name, loaded_file in namespace.items():
        if isinstance(loaded_file, pinftc.ScenarioFile):
            assert isinstance(loaded_file.scenario, pinftc.Scenario), name
            assert loaded_file.controllers, name
            for requested in re.findall(r"load_scenario_file\(\s*\"([^\"]+)\"", code):
                assert loaded_file.source is not None
                assert requested in (loaded_file.source.stem, str(loaded_file.source)), requested
            checked += 1
    for name, loop in namespace.items():
        if isinstance(loop, pinftc.DigitalController):  # a hand-written control loop ran
            assert loop.steps > 0, name
            assert np.all(np.isfinite(loop.z)), name
            checked += 1
    assert checked, "the block defines nothing this test can check"
