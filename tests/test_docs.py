"""The documentation site (docs/): built with warnings as errors, from the code's own outputs.

One quick build per test session (``PINFTC_DOCS_QUICK=1``: examples run with short
durations), then checks on the HTML: every public name in the reference, the CLI help of
every subcommand, tutorials that ran, Table 2 and the performance table from the code's
outputs, and (Chromium) figures that load. Plus: the extension's checks fail a build,
docstring examples run, and the files that cite the method cite docs/method.md.
"""

from __future__ import annotations

import asyncio
import base64
import doctest
import html
import importlib
import io
import json
import os
import pkgutil
import re
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from _truths import PAPER_REF, Direct

import pinftc

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
BUILD = ["-m", "sphinx", "-W", "--keep-going", "-b", "html"]
"""The build command of the README (``python -m sphinx -W --keep-going -b html docs ...``)."""

# Files that must explain the method without outside files. The lead extends this to
# every file of the package, README, docs and examples once the remaining citations are
# replaced (CHECK_EVERY_FILE = True); until then, the files this branch owns.
CHECK_EVERY_FILE = True
OWNED = [
    "README.md",
    "docs/method.md",
    "docs/index.md",
    "docs/results.md",
    "docs/reference/index.md",
    "docs/tutorials_header.rst",
    "docs/conf.py",
    "docs/_ext/pinftc_docs.py",
    "pinftc/report.py",
    "pinftc/reproduce.py",
    "pinftc/plotting.py",
    "examples/paper_two_link.py",
    "examples/control_loop.py",
    "examples/custom_urdf.py",
    "examples/panda_fault_tolerance.py",
    "examples/mujoco_plant.py",
    "examples/fault_campaign.py",
]
OUTSIDE_CITATION = re.compile(r"\bSPEC\b|SPEC\.md|(?i:shared folder)|/work/shared")


def public_names() -> list[str]:
    return [n for n in pinftc.__all__ if not (n.startswith("__") and n.endswith("__"))]


def build_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PINFTC_DOCS_QUICK"] = "1"
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh quick build of the site (warnings are errors)."""
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [sys.executable, *BUILD, "-d", str(out / "doctrees"), str(DOCS), str(out / "html")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=build_env(),
        timeout=900,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-6000:]
    assert "WARNING" not in proc.stderr, proc.stderr[-6000:]
    return out / "html"


def text_of(page: Path) -> str:
    """Visible text of an HTML page (tags dropped, entities decoded)."""
    raw = page.read_text(encoding="utf-8")
    raw = re.sub(r"<(script|style)\b.*?</\1>", " ", raw, flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", "", raw))


# ------------------------------------------------------------------- the README command


def test_readme_gives_the_one_build_command() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    command = (
        'python -m pip install ".[docs]" && '
        "python -m sphinx -W --keep-going -b html docs docs/_build/html"
    )
    assert command in readme
    assert command.split("&& python ", 1)[1].split()[:6] == [*BUILD]
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    # The gallery runs a campaign (a pandas table) and the MuJoCo plant: the docs extra
    # alone must install them (it once lacked pandas, hidden by CI's test extra).
    docs = _resolved_extra("docs", extras)
    assert {"pandas", "pyarrow", "mujoco", "sphinx", "sphinx-gallery"} <= docs, docs
    # and CI builds the site from the docs extra alone, in a venv of its own
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    venv_at = ci.index("python -m venv")
    assert ci.index('python -m pip install --quiet ".[docs]"', venv_at) < ci.index('".[test]"')
    assert "python -m sphinx -W --keep-going -q -b html docs docs/_build/html" in ci


def _resolved_extra(name: str, extras: dict[str, list[str]]) -> set[str]:
    """Distribution names an extra installs, its ``pinftc[...]`` references followed."""
    out: set[str] = set()
    for requirement in extras[name]:
        nested = re.fullmatch(r"pinftc\[([^\]]+)\]", requirement.strip())
        if nested:
            for extra in nested.group(1).split(","):
                out |= _resolved_extra(extra.strip(), extras)
        else:
            out.add(re.split(r"[<>=!~;\[ ]", requirement, maxsplit=1)[0].lower())
    return out


# ------------------------------------------------------------------------- the build


def test_every_public_name_is_in_the_reference(site: Path) -> None:
    api = (site / "_generated" / "api.html").read_text(encoding="utf-8")
    missing = [n for n in public_names() if f'id="pinftc.{n}"' not in api]
    assert not missing
    # and the reference has a summary line for each
    table = api.split('id="pinftc.')[0]
    assert all(f"pinftc.{n}" in table for n in public_names())


def _subcommands(parser: object) -> dict[str, object]:
    import argparse

    assert isinstance(parser, argparse.ArgumentParser)
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_cli_page_has_the_help_of_every_subcommand(
    site: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pinftc.cli import build_parser

    monkeypatch.setenv("COLUMNS", "100")
    page = text_of(site / "_generated" / "cli.html")
    parser = build_parser()
    helps = {"pinftc": parser.format_help()}
    helps |= {f"pinftc {n}": p.format_help() for n, p in _subcommands(parser).items()}  # type: ignore[attr-defined]
    assert len(helps) >= 5
    for command, text in helps.items():
        assert f"{command} --help" in page, command
        for line in text.splitlines():
            assert line.rstrip() in page, (command, line)


def test_tutorials_ran_every_example_now(site: Path) -> None:
    """One page per examples/*.py with its printed output; the paper one has its figures."""
    for script in sorted((ROOT / "examples").glob("*.py")):
        page = site / "tutorials" / f"{script.stem}.html"
        assert page.is_file(), script.name
        raw = page.read_text(encoding="utf-8")
        assert "sphx-glr-script-out" in raw, script.name  # printed output captured
        assert "Traceback" not in text_of(page), script.name
        if '"--plot"' in script.read_text(encoding="utf-8"):  # it draws: its figures are shown
            assert re.search(rf'<img src="\.\./_images/sphx_glr_{script.stem}_\d+\.png"', raw)
    paper = site / "tutorials" / "paper_two_link.html"
    text = text_of(paper)
    # the quick build's --duration reached the script: its output is from this run
    assert "T = 0.4 s" in text
    assert "AFTSMC, paper gains: status completed" in text
    images = re.findall(
        r'<img src="\.\./(_images/sphx_glr_paper_two_link_\d+\.png)"', paper.read_text()
    )
    assert len(images) == 3  # tracking, errors, control
    for rel in images:
        data = (site / rel).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, rel


def table_rows(page: Path) -> list[list[str]]:
    """The cells of every table row of an HTML page, as visible text."""
    raw = page.read_text(encoding="utf-8")
    rows = []
    for row in re.findall(r"<tr\b.*?</tr>", raw, flags=re.S):
        cells = re.findall(r"<t[dh]\b[^>]*>(.*?)</t[dh]>", row, flags=re.S)
        rows.append([html.unescape(re.sub(r"<[^>]+>", "", c)).strip() for c in cells])
    return rows


def test_table2_is_computed_by_the_code(site: Path) -> None:
    """The paper-gain AFTSMC peak u1 on the page equals (S13) written out at t = 0."""
    from pinftc.reproduce import PAPER_TABLE2, TABLE2_METRICS

    rows = {r[0]: r for r in table_rows(site / "results.html") if r}
    header = rows["metric"]
    assert header[:4] == ["metric", "unit", "paper: proposed", "ours: aftsmc"]
    for metric in TABLE2_METRICS:
        row = rows[metric]
        for key, column in (("aftsmc", 2), ("ref25", 4), ("ref27", 6)):
            assert float(row[column]) == PAPER_TABLE2[metric][key], (metric, key)
    direct = Direct(
        pinftc.load_robot("two_link").scaled(0.98), 0.02, 200.0, 0.9, 10.0, 0.1, 0.01, 0.5, 1.0, 1.0
    )
    q0, v0 = np.array([0.5, 0.5]), np.zeros(2)
    qd0, vd0, ad0 = PAPER_REF(0.0)
    tau0 = direct.torque(q0, v0, q0 - qd0, v0 - vd0, ad0, np.zeros(2))
    assert rows["peak_u1"][1] == "N m"
    assert rows["peak_u1"][3] == f"{abs(tau0[0]):.4g}"
    assert "paper-control.png" in (site / "results.html").read_text()


def test_performance_table_is_read_from_the_benchmark_file(site: Path) -> None:
    data = json.loads((ROOT / "benchmarks" / "results" / "bench_simulation.json").read_text())
    rows = table_rows(site / "results.html")
    names = list(data["rows"])
    (header,) = [r for r in rows if r[1:] == names]
    body = {r[0]: r[1:] for r in rows[rows.index(header) + 1 :] if len(r) == len(header)}
    for label, key, fmt in (
        ("AFTSMC evaluation, torque() + state_derivative() [µs, median]", "api", "{:.2f}"),
        ("pinftc.simulate, AFTSMC, whole 10 s scenario [s]", "aftsmc", "{:.3f}"),
        ("minimal Pinocchio + NumPy BS3 loop, computed torque [s]", "minimal", "{:.3f}"),
    ):
        assert body[label] == [fmt.format(data["rows"][n][key]) for n in names], label
    ratio = [f"{data['rows'][n]['aftsmc'] / data['rows'][n]['minimal']:.2f}×" for n in names]
    assert body["AFTSMC simulation ÷ minimal loop"] == ratio
    assert data["meta"]["date"] in text_of(site / "results.html")


def test_method_page_has_every_equation_and_interpretation(site: Path) -> None:
    source = (DOCS / "method.md").read_text(encoding="utf-8")
    for number in range(1, 28):
        assert f"\\tag{{S{number}}}" in source, number  # rendered as (S<n>) by MathJax
    section9 = source.split("## 9. Interpretations", 1)[1].split("\n## ", 1)[0]
    assert [int(m) for m in re.findall(r"^(\d+)\. ", section9, flags=re.M)] == list(range(1, 9))
    page = (site / "method.html").read_text(encoding="utf-8")
    assert "\\tag{S27}" in page and "mathjax/tex-chtml.js" in page  # MathJax shipped locally
    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()


# -------------------------------------------------------- the checks fail a bad build


def test_broken_reference_missing_docstring_and_unknown_option_fail_the_build(
    tmp_path: Path,
) -> None:
    """The site's own checks, on a small project: each problem is reported, the build fails."""
    src = tmp_path / "src"
    src.mkdir()
    (tmp_path / "probe_mod.py").write_text(
        '"""A probe module."""\n\ndef undocumented(x: int) -> int:\n    return x\n'
    )
    (src / "conf.py").write_text(
        "import sys\n"
        f"sys.path[:0] = [{str(DOCS / '_ext')!r}, {str(tmp_path)!r}]\n"
        "extensions = ['sphinx.ext.autodoc', 'sphinx.ext.napoleon', 'pinftc_docs']\n"
        "nitpicky = True\n"
        "pinftc_docs_checked_prefixes = ('probe_mod.',)\n"
    )
    (src / "index.rst").write_text(
        "Probe\n=====\n\n"
        "See :class:`pinftc.NoSuchThing`.\n\n"
        ".. autofunction:: probe_mod.undocumented\n\n"
        ".. autofunction:: pinftc.simulate\n   :no-such-option:\n"
    )
    proc = subprocess.run(
        [sys.executable, *BUILD, "-q", str(src), str(tmp_path / "out")],
        capture_output=True,
        text=True,
        env=build_env(),
        timeout=300,
        check=False,
    )
    assert proc.returncode != 0
    assert "pinftc.NoSuchThing" in proc.stderr
    assert "probe_mod.undocumented has no docstring" in proc.stderr
    assert "no-such-option" in proc.stderr


def test_gallery_docstring_gets_a_title_and_literal_usage() -> None:
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import pinftc_docs
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    text = pinftc_docs.gallery_docstring(
        "One line summary.\n\nMore text.\n\npython examples/x.py --duration 2\n"
    )
    lines = text.splitlines()
    assert lines[:2] == ["One line summary", "================"]
    assert "::" in lines and "    python examples/x.py --duration 2" in lines
    assert pinftc_docs.escape_bars("max |e1| and ``|x|``") == "max \\|e1\\| and ``|x|``"


# --------------------------------------------------------------------- doctests run


def test_docstring_examples_run() -> None:
    """Every ``>>>`` example in pinftc's docstrings runs and prints what it says."""
    attempted = 0
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    names = ["pinftc"] + [
        info.name
        for info in pkgutil.walk_packages(pinftc.__path__, "pinftc.")
        if not info.name.startswith("pinftc.viewer._")
    ]
    out = io.StringIO()
    for name in names:
        module = importlib.import_module(name)
        for test in finder.find(module, name):
            result = runner.run(test, out=out.write)
            attempted += result.attempted
    assert runner.failures == 0, out.getvalue()
    assert attempted >= 2  # pinftc.report.metric_unit has two


# ------------------------------------------------- the project explains itself alone


def test_owned_files_cite_the_project_method_not_outside_files() -> None:
    """No 'SPEC', 'SPEC.md' or 'shared folder' citation: users have docs/method.md only."""
    if CHECK_EVERY_FILE:
        files = [
            *ROOT.glob("pinftc/**/*.py"),
            ROOT / "README.md",
            *(p for p in DOCS.rglob("*") if p.suffix in (".md", ".py", ".rst")),
            *ROOT.glob("examples/**/*.py"),
            *ROOT.glob("scenarios/*.toml"),
            *ROOT.glob("urdf/*.urdf"),
            *ROOT.glob("benchmarks/*.py"),
        ]
        files = [p for p in files if not {"_build", "_generated", "tutorials"} & set(p.parts)]
    else:
        files = [ROOT / name for name in OWNED]
    offenders = []
    for path in files:
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if OUTSIDE_CITATION.search(line):
                offenders.append(f"{path.relative_to(ROOT)}:{number}: {line.strip()}")
    assert not offenders, "\n".join(offenders)
    assert len(files) >= len(OWNED)


# ----------------------------------------------------------------------- in Chromium


@pytest.mark.browser
def test_front_page_and_tutorial_show_their_figures_in_chromium(site: Path, tmp_path: Path) -> None:
    """Loaded in headless Chromium (no network): every image decodes and is drawn.

    Checks each <img> (complete, natural size > 0) and, on a screenshot, that the
    figure's box is not blank (a broken image draws only an icon).
    """
    from test_browser import FLAGS, DevTools, chromium
    from tornado.websocket import websocket_connect

    cmd = [
        chromium(),
        *FLAGS,
        f"--user-data-dir={tmp_path / 'profile'}",
        "--remote-debugging-address=127.0.0.1",
        "--remote-debugging-port=0",
        "--window-size=1200,1600",
        "about:blank",
    ]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    try:
        port = None
        assert proc.stderr is not None
        for line in proc.stderr:
            if m := re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", line):
                port = int(m.group(1))
                break
        assert port, "chromium did not open its DevTools endpoint on 127.0.0.1"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=30) as r:
            (target,) = [t for t in json.load(r) if t["type"] == "page"]

        ready = "document.readyState === 'complete' ? document.images.length : null"

        def probe(index: int) -> str:
            return (
                f"(() => {{ const i = document.images[{index}]; i.scrollIntoView();"
                " const r = i.getBoundingClientRect();"
                " return [i.getAttribute('src'), i.complete, i.naturalWidth, i.naturalHeight,"
                " r.left, r.top, r.width, r.height, window.devicePixelRatio]; })()"
            )

        async def visit(page: Path) -> list[tuple[list[object], np.ndarray]]:
            ws = await websocket_connect(target["webSocketDebuggerUrl"], max_message_size=1 << 27)
            tools = DevTools(ws)
            await tools.call("Page.navigate", url=page.resolve().as_uri())
            count = None
            for _ in range(300):
                count = await tools.evaluate(ready)
                if count is not None:
                    break
                await asyncio.sleep(0.05)
            assert count, f"{page.name}: no images, or the page never loaded"
            shots = []
            for index in range(count):
                info = await tools.evaluate(probe(index))
                await asyncio.sleep(0.2)
                shot = await tools.call("Page.captureScreenshot", format="png")
                from PIL import Image

                pixels = np.asarray(
                    Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB"),
                    dtype=float,
                )
                shots.append((info, pixels))
            ws.close()
            return shots

        results = {
            name: asyncio.run(visit(site / name))
            for name in ("index.html", "tutorials/paper_two_link.html")
        }
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    for name, shots in results.items():
        figures = [(i, p) for i, p in shots if str(i[0]).endswith(".png")]
        assert figures, f"{name}: no PNG figure"
        for info, pixels in figures:
            src, complete, width, height, left, top, box_w, box_h, ratio = info
            assert complete and width > 300 and height > 200, (name, src, info)
            assert box_w > 300 and box_h > 100, (name, src, "not laid out", info)
            r = float(ratio)
            x0, y0 = max(0, int(left * r)), max(0, int(top * r))
            x1 = min(pixels.shape[1], int((left + box_w) * r))
            y1 = min(pixels.shape[0], int((top + box_h) * r))
            region = pixels[y0:y1, x0:x1]
            assert region.size, (name, src, info)
            drawn = float(np.mean(np.any(np.abs(region - 255.0) > 40.0, axis=-1)))
            assert drawn > 0.03, (name, src, f"only {drawn:.1%} of the figure box is drawn")


def test_site_leaks_no_local_path_and_downloads_are_the_examples(site: Path) -> None:
    """Nothing on the site names this machine's folders; "Download" gives examples/*.py."""
    leaks = [
        str(path.relative_to(site))
        for path in site.rglob("*")
        if path.is_file()
        and ".doctrees" not in path.parts
        and path.suffix != ".png"
        and str(ROOT) in path.read_text(encoding="utf-8", errors="replace")
    ]
    assert not leaks
    for script in sorted((ROOT / "examples").glob("*.py")):
        (download,) = site.glob(f"_downloads/*/{script.name}")
        assert download.read_bytes() == script.read_bytes(), script.name
