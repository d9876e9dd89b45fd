"""The README tells the truth: its set-up commands match .ci/run and its Python snippets run."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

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


@pytest.mark.parametrize("index", range(len(_python_blocks())))
def test_python_snippet_runs(index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # snippets may write files
    code = _python_blocks()[index]
    exec(compile(code, f"README.md python block {index}", "exec"), {"__name__": "__readme__"})
