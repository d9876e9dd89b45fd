"""Sphinx extension of pinftc's documentation site: every generated page comes from the code.

At configuration time (:func:`generate`), before Sphinx reads a source file, it writes
``docs/_generated/``:

* ``api.rst``: one autodoc entry per name in ``pinftc.__all__`` (dunders aside), so a name
  added to ``__all__`` appears without editing the docs; ``modules.rst``: the public
  names of the submodules users import from (``pinftc.plotting``, ``pinftc.viewer``...);
* ``cli.md``: ``pinftc --help`` and the help of every subcommand, by walking the argparse
  parser of :func:`pinftc.cli.build_parser`;
* ``table2.md`` and ``figures/``: the paper's Table 2 next to ours, computed at build time by
  :func:`pinftc.reproduce.reproduce` (experiment ``paper``, tuned gains, no playback pages),
  with the reproduction's figures;
* ``performance.md``: the performance table, read from the benchmark's output file
  ``benchmarks/results/bench_simulation.json`` (written by
  ``python benchmarks/bench_simulation.py --json ...``);
* ``gallery_src/``: a copy of ``examples/`` for sphinx-gallery. Each example keeps its code
  as is; its module docstring becomes the page's text with the first line as the title,
  and a hidden preamble sets ``__doc__`` and ``__file__`` as ``python example.py`` would.

sphinx-gallery then runs every copied example (:func:`example_argv` gives the command
line; with ``PINFTC_DOCS_QUICK=1`` examples get short ``--duration`` values) and
:func:`png_scraper` collects the figures an example writes with ``--plot DIR``.

Checks (warnings, turned into errors by ``-W``): a public name without a docstring, and a
cross-reference that Sphinx cannot resolve. References written relative to the module they
appear in (``:class:`Result``` inside ``pinftc.plotting``) are resolved to the documented
object only when it is the very same Python object.
"""

from __future__ import annotations

import ast
import builtins
import contextlib
import importlib
import inspect
import io
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

from sphinx.application import Sphinx
from sphinx.util import logging

logger = logging.getLogger("pinftc_docs")

DOCS = Path(__file__).resolve().parent.parent
ROOT = DOCS.parent
GENERATED = DOCS / "_generated"
GALLERY_SRC = GENERATED / "gallery_src"
FIGURES = GENERATED / "example_figures"
BENCHMARK_FILE = ROOT / "benchmarks" / "results" / "bench_simulation.json"

QUICK_ENV = "PINFTC_DOCS_QUICK"
"""Set to 1 to run the examples with short durations (the suite's docs build)."""

QUICK_DURATION = "0.4"
"""``--duration`` [s] of every example that takes one, in a quick build."""

SKIPPED_MODULES = ("pinftc.commands.",)
"""Module prefixes left out of the submodule reference (the CLI page documents the
commands)."""

EXTERNAL = (
    "numpy",
    "np",
    "pinocchio",
    "pin",
    "matplotlib",
    "pathlib",
    "collections",
    "typing",
    "types",
    "os",
    "io",
    "argparse",
    "concurrent",
    "dataclasses",
    "enum",
    "abc",
    "datetime",
    "threading",
    "subprocess",
    "warnings",
    "dask",
    "distributed",
    "pandas",
    "pyarrow",
    "mujoco",
    "optuna",
    "meshcat",
    "yourdfpy",
    "numba",
    "tomllib",
    "tomli",
    "Path",
    "ndarray",
    "NDArray",
    "Array",
    "ArrayLike",
)
"""Targets outside pinftc: no intersphinx (the build is offline), so these stay unlinked."""


# ----------------------------------------------------------------------------- helpers


def public_names() -> list[str]:
    """``pinftc.__all__`` without dunders, in order."""
    import pinftc

    return [n for n in pinftc.__all__ if not (n.startswith("__") and n.endswith("__"))]


def _directive(module: str, name: str, obj: Any) -> list[str]:
    target = f"{module}.{name}"
    if inspect.isclass(obj) and not is_alias(obj):
        kind = "autoexception" if issubclass(obj, BaseException) else "autoclass"
        return [
            f".. {kind}:: {target}",
            "   :members:",
            "   :show-inheritance:",
            "",
        ]
    if inspect.isfunction(obj) or inspect.isbuiltin(obj):
        return [f".. autofunction:: {target}", ""]
    return _data_directive(module, name, obj)


def is_alias(obj: Any) -> bool:
    """A typing alias such as ``Callable[[float], None]`` (documented as data)."""
    return type(obj).__module__ in ("typing", "types", "collections.abc") and not isinstance(
        obj, type
    )


def is_documented_as_code(obj: Any) -> bool:
    """Classes and functions: autodoc reads their docstrings; the rest is data."""
    return (inspect.isclass(obj) and not is_alias(obj)) or inspect.isroutine(obj)


def attribute_doc(name: str, obj: Any) -> tuple[str, list[str]]:
    """(defining module, docstring lines) of a module-level constant of pinftc.

    The docstring is the string literal under the assignment (as autodoc reads it) in the
    module whose ``__all__`` exports ``name`` with this very value and that assigns it.
    """
    from sphinx.pycode import ModuleAnalyzer

    for module in _submodules():
        if getattr(module, name, None) is not obj or name not in getattr(module, "__all__", ()):
            continue
        try:
            docs = ModuleAnalyzer.for_module(module.__name__).find_attr_docs()
        except Exception:  # noqa: BLE001 (no source: keep looking)
            continue
        if ("", name) in docs:
            return module.__name__, list(docs[("", name)])
    return "pinftc", []


def _data_directive(module: str, name: str, obj: Any) -> list[str]:
    target = f"{module}.{name}"
    _, doc = attribute_doc(name, obj)
    lines = [f".. py:data:: {name}", f"   :module: {module}"]
    if type(obj).__module__ == "builtins":
        lines.append(f"   :type: {type(obj).__name__}")
    lines.append("")
    lines += [f"   {escape_bars(line)}" if line.strip() else "" for line in doc]
    if not any(line.strip() for line in doc):
        logger.warning(f"{target} has no docstring", type="pinftc", subtype="docstring")
    return [*lines, ""]


def _submodules() -> list[Any]:
    import pkgutil

    import pinftc

    out = [pinftc]
    for info in pkgutil.walk_packages(pinftc.__path__, "pinftc."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        if info.name.startswith(SKIPPED_MODULES):
            continue
        with contextlib.suppress(ImportError):
            out.append(importlib.import_module(info.name))
    return out


def write_if_changed(path: Path, text: str) -> None:
    """Write ``text`` unless the file already holds it (keeps Sphinx's incremental build)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


_LITERAL = re.compile(r"(``.+?``|:[\w:]+:`[^`]*`|`[^`]*`_?|\$[^$]+\$)")


def escape_bars(line: str) -> str:
    """Escape ``|`` outside literals and roles.

    pinftc's docstrings write |x| for absolute values, never reST substitutions.
    """
    parts = _LITERAL.split(line)
    return "".join(
        part if i % 2 else part.replace("\\|", "|").replace("|", "\\|")
        for i, part in enumerate(parts)
    )


def summary(obj: Any, name: str) -> str:
    """First sentence of an object's docstring (for data: its attribute docstring)."""
    if is_documented_as_code(obj):
        doc = inspect.getdoc(obj) or ""
    else:
        doc = "\n".join(attribute_doc(name, obj)[1])
    first = doc.strip().split("\n\n", 1)[0].replace("\n", " ")
    return escape_bars(first)


# ------------------------------------------------------------------------------ API


def api_page() -> str:
    """The reST of the top-level API page: every name of ``pinftc.__all__``."""
    import pinftc

    lines = [
        "Top-level API (``pinftc``)",
        "==========================",
        "",
        "Every public name of the package, generated from ``pinftc.__all__``: what",
        "``import pinftc`` gives you. Equation numbers such as (S13) refer to :doc:`/method`.",
        "",
        ".. currentmodule:: pinftc",
        "",
        ".. list-table::",
        "   :widths: 30 70",
        "",
    ]
    names = public_names()
    for name in names:
        lines += [
            f"   * - :py:obj:`~pinftc.{name}`",
            f"     - {summary(getattr(pinftc, name), name) or ' '}",
        ]
    lines.append("")
    for name in names:
        obj = getattr(pinftc, name)
        heading = f"``{name}``"
        lines += [heading, "-" * len(heading), ""]
        lines += _directive("pinftc", name, obj)
    return "\n".join(lines) + "\n"


def modules_page() -> str:
    """The reST of the submodule page: each public module's own names not documented yet."""
    import pinftc

    seen_objects = {id(getattr(pinftc, n)) for n in public_names()}
    seen_data: set[tuple[str, str]] = set()
    lines = [
        "Submodules",
        "==========",
        "",
        "Every public module, with the names it exports that ``pinftc`` does not: plots,",
        "playback, the reproduction, the arm-derived defaults, output helpers. Names that",
        "``pinftc`` re-exports are documented once, in :doc:`api`.",
        "",
    ]
    for module in _submodules()[1:]:
        module_name = module.__name__
        entries: list[str] = []
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if is_documented_as_code(obj):
                if id(obj) in seen_objects:
                    continue
                seen_objects.add(id(obj))
            else:
                key = (attribute_doc(name, obj)[0], name)
                if key in seen_data or any(
                    getattr(pinftc, n, None) is obj and n == name for n in public_names()
                ):
                    continue
                seen_data.add(key)
            entries += _directive(module_name, name, obj)
        heading = f"``{module_name}``"
        lines += [heading, "-" * len(heading), "", f".. automodule:: {module_name}"]
        # pinftc.feasibility is also a function of that name (documented in api): the
        # module's entry must not claim the same object name.
        if getattr(pinftc, module_name.removeprefix("pinftc."), module) is not module:
            lines.append("   :no-index:")
        lines.append("")
        lines += entries
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ CLI


def _subparsers(parser: Any) -> dict[str, Any]:
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def cli_page() -> str:
    """Markdown of ``pinftc --help`` and every subcommand's help (argparse, 100 columns)."""
    from pinftc.cli import build_parser

    previous = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        parser = build_parser()
        sections = [("pinftc --help", parser.format_help())]
        stack = [("pinftc", parser)]
        while stack:
            prefix, current = stack.pop(0)
            for name, sub in _subparsers(current).items():
                command = f"{prefix} {name}"
                sections.append((f"{command} --help", sub.format_help()))
                stack.append((command, sub))
    finally:
        if previous is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = previous
    lines = [
        "# Command line",
        "",
        "Generated at build time from the argparse parser of `pinftc.cli.build_parser()`: the",
        "output of `--help` for the command and each subcommand, as you get it in a terminal.",
        "",
    ]
    for title, text in sections:
        lines += [f"## `{title}`", "", "```text", text.rstrip(), "```", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------------ results


def _fmt(x: float | None) -> str:
    import math

    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.4g}"


def table2_page(figures_dir: Path) -> str:
    """Table 2 beside ours, from a reproduction run now (experiment ``paper``, tuned gains)."""
    from pinftc.report import metric_unit
    from pinftc.reproduce import PAPER_TABLE2, TABLE2_METRICS, TUNED_KEY, reproduce

    with tempfile.TemporaryDirectory(prefix="pinftc-docs-") as tmp:
        out = Path(tmp) / "reproduce"
        summary = reproduce(out, gains="tuned", experiments=["paper"], html=False)
        metrics = summary.metrics["paper"]
        figures_dir.mkdir(parents=True, exist_ok=True)
        figures = []
        for path in summary.figures:
            source = out / path
            target = figures_dir / source.name
            data = source.read_bytes()
            if not target.exists() or target.read_bytes() != data:
                target.write_bytes(data)
            figures.append(target.name)
    names = {"aftsmc": "proposed", "ref25": "Ref. [25]", "ref27": "Ref. [27]"}
    header = ["metric", "unit"]
    for key in ("aftsmc", "ref25", "ref27"):
        header += [f"paper: {names[key]}", f"ours: `{key}`"]
    header.append(f"ours: `{TUNED_KEY}`")
    rows = []
    for metric in TABLE2_METRICS:
        row = [f"`{metric}`", metric_unit(metric)]
        for key in ("aftsmc", "ref25", "ref27"):
            row += [f"{PAPER_TABLE2[metric][key]:g}", _fmt(metrics[key].get(metric))]
        row.append(_fmt(metrics[TUNED_KEY].get(metric)))
        rows.append(row)
    extra = ("post_fault_steady_state_error_e1", "chattering_index")
    for metric in extra:
        row = [f"`{metric}`", metric_unit(metric)]
        for key in ("aftsmc", "ref25", "ref27"):
            row += ["–", _fmt(metrics[key].get(metric))]
        row.append(_fmt(metrics[TUNED_KEY].get(metric)))
        rows.append(row)
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(r) + " |" for r in rows),
        "",
    ]
    lines += [
        'Computed while this page was built, by `pinftc.reproduce.reproduce(gains="tuned", '
        'experiments=["paper"])`, the code behind `pinftc reproduce`: the paper scenario '
        "(10 s, BS3, h = 5e-4 s, fault at 5 s). `ref25` and `ref27` are reconstructions "
        "(Interpretation 8). The paper's values are as printed in its Table 2.",
        "",
    ]
    captions = {
        "tracking": "Joint angles against the reference (the paper's Figure 3).",
        "errors": "Tracking errors e1, e2 and their magnitudes (the paper's Figure 4).",
        "control": "Commanded torques (the paper's Figure 5).",
    }
    for name in figures:
        kind = name.removesuffix(".png").rsplit("-", 1)[-1]
        lines += [
            f"```{{figure}} /_generated/figures/{name}",
            f":alt: {captions.get(kind, kind)}",
            "",
            captions.get(kind, kind),
            "```",
            "",
        ]
    return "\n".join(lines)


def performance_page() -> str:
    """The performance table from the benchmark's output file."""
    if not BENCHMARK_FILE.exists():
        raise RuntimeError(
            f"{BENCHMARK_FILE} is missing: run `python benchmarks/bench_simulation.py --json "
            f"{BENCHMARK_FILE.relative_to(ROOT)}` once"
        )
    data = json.loads(BENCHMARK_FILE.read_text(encoding="utf-8"))
    rows = data["rows"]
    names = list(rows)
    table = [
        ("AFTSMC evaluation, `torque()` + `state_derivative()` [µs, median]", "api", "{:.2f}"),
        ("AFTSMC evaluation in the compiled loop [µs, median]", "loop", "{:.2f}"),
        ("minimal Pinocchio + NumPy BS3 loop, computed torque [s]", "minimal", "{:.3f}"),
        ("`pinftc.simulate`, CTC, whole 10 s scenario [s]", "ctc", "{:.3f}"),
        ("`pinftc.simulate`, AFTSMC, whole 10 s scenario [s]", "aftsmc", "{:.3f}"),
        ("`pinftc.simulate`, AFTSMC, generic path [s]", "generic", "{:.3f}"),
    ]
    header = ["", *names]
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for label, key, fmt in table:
        lines.append("| " + " | ".join([label, *(fmt.format(rows[n][key]) for n in names)]) + " |")
    lines.append(
        "| AFTSMC simulation ÷ minimal loop | "
        + " | ".join(f"{rows[n]['aftsmc'] / rows[n]['minimal']:.2f}×" for n in names)
        + " |"
    )
    meta = data.get("meta", {})
    lines += [
        "",
        f"Read from `benchmarks/results/bench_simulation.json`, written by "
        f"`python benchmarks/bench_simulation.py --json ...` on {meta.get('date', '?')} "
        f"({meta.get('mode', '?')} mode, {meta.get('cores', '?')} cores, load average "
        f"{meta.get('load_before', '?')} before the run; pinftc {meta.get('pinftc', '?')}, "
        f"Pinocchio {meta.get('pinocchio', '?')}). Rerun the benchmark to refresh it.",
        "",
    ]
    return "\n".join(lines)


# ------------------------------------------------------------------------- gallery


_TITLE_RULE = re.compile(r"^([=\-~^\"'`#*+])\1{2,}\s*$")


def gallery_docstring(doc: str) -> str:
    """An example's docstring as sphinx-gallery page text: first line as an reST title.

    Indented lines and command lines (``python ...``, ``pinftc ...``: usage) become a
    literal block. Docstrings that already start with a
    title (a line followed by an underline) are kept as they are.
    """
    lines = doc.strip("\n").splitlines()
    if len(lines) >= 2 and _TITLE_RULE.match(lines[1]):
        return doc
    title = lines[0].strip().rstrip(".")
    body: list[str] = []
    in_literal = False
    for line in lines[1:]:
        indented = line.startswith("    ") or line.startswith(("python ", "pinftc "))
        if indented and not in_literal:
            if body and body[-1].strip():
                body.append("")
            body += ["::", ""]
            in_literal = True
        elif not indented and line.strip() and in_literal:
            body.append("")
            in_literal = False
        body.append(line if not indented or line.startswith(" ") else "    " + line)
    return "\n".join([title, "=" * len(title), "", *body]).rstrip() + "\n"


def copy_gallery(examples: Path, target: Path) -> list[Path]:
    """Copy ``examples/`` to ``target`` for sphinx-gallery (see the module docstring)."""
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(examples, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    header = (DOCS / "tutorials_header.rst").read_text(encoding="utf-8")
    (target / "GALLERY_HEADER.rst").write_text(header, encoding="utf-8")
    written = []
    for source in sorted(examples.glob("*.py")):
        text = source.read_text(encoding="utf-8")
        tree = ast.parse(text)
        doc = ast.get_docstring(tree, clean=False)
        if doc is None or not isinstance(tree.body[0], ast.Expr):
            raise RuntimeError(f"{source}: an example needs a module docstring (its page's text)")
        end = tree.body[0].end_lineno or 1
        future = [
            node
            for node in tree.body[1:]
            if isinstance(node, ast.ImportFrom) and node.module == "__future__"
        ]
        split = max([end, *(node.end_lineno or end for node in future)])
        lines = text.splitlines()
        head = "\n".join(lines[end:split])
        rest = "\n".join(lines[split:])
        copy = (
            f'"""{gallery_docstring(doc)}"""\n'
            f"{head}\n"
            "# sphinx_gallery_start_ignore\n"
            f"__doc__ = {doc!r}\n"
            # sphinx-gallery runs an example in its own folder: a path without this machine's
            f"__file__ = __import__('os').path.abspath({source.name!r})\n"
            "# sphinx_gallery_end_ignore\n"
            f"{rest}\n"
        )
        (target / source.name).write_text(copy, encoding="utf-8")
        written.append(target / source.name)
    return written


def example_argv(gallery_conf: dict[str, Any], script_vars: dict[str, Any]) -> list[str]:
    """Command-line arguments of an example run by sphinx-gallery.

    ``--plot DIR`` if the example takes it (its figures go to ``DIR``, collected by
    :func:`png_scraper`); ``--duration`` :data:`QUICK_DURATION` in a quick build.
    """
    source = Path(script_vars["src_file"])
    text = source.read_text(encoding="utf-8")
    argv: list[str] = []
    if '"--plot"' in text:
        folder = FIGURES / source.stem
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        argv += ["--plot", str(folder)]
    if os.environ.get(QUICK_ENV) == "1" and '"--duration"' in text:
        argv += ["--duration", QUICK_DURATION]
    return argv


def png_scraper(block: Any, block_vars: dict[str, Any], gallery_conf: dict[str, Any]) -> str:
    """sphinx-gallery scraper: the PNGs an example wrote to its ``--plot`` folder, in order."""
    from sphinx_gallery.scrapers import figure_rst

    folder = FIGURES / Path(block_vars["src_file"]).stem
    if not folder.is_dir():
        return ""
    images = []
    for png in sorted(folder.glob("*.png"), key=lambda p: (p.stat().st_mtime_ns, p.name)):
        image_path = Path(next(block_vars["image_path_iterator"]))
        shutil.move(str(png), image_path)
        images.append(image_path)
    if not images:
        return ""
    return "\n".join(figure_rst([p], gallery_conf["src_dir"]) for p in images)


# ------------------------------------------------------------------------ generate


def generate(quick: bool | None = None) -> None:
    """Write every generated source under ``docs/_generated`` (see the module docstring)."""
    GENERATED.mkdir(exist_ok=True)
    write_if_changed(GENERATED / "api.rst", api_page())
    write_if_changed(GENERATED / "modules.rst", modules_page())
    write_if_changed(GENERATED / "cli.md", cli_page())
    write_if_changed(GENERATED / "performance.md", performance_page())
    with contextlib.redirect_stdout(io.StringIO()):
        write_if_changed(GENERATED / "table2.md", table2_page(GENERATED / "figures"))
    copy_gallery(ROOT / "examples", GALLERY_SRC)


# ------------------------------------------------------------------------- checks


def _prepare_docstring(
    app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """Before napoleon: plain-text notation that reST would misread.

    ``|x|`` is an absolute value, not a substitution; a property docstring starting with
    "Dimension of z: ..." is prose, not napoleon's inline "type: description".
    """
    if not name.startswith("pinftc"):
        return
    lines[:] = _split_grouped_attributes([escape_bars(line) for line in lines])


_GROUPED = re.compile(r"^(\s+)(\w+(?:, \w+)+): (.*)$")


def _split_grouped_attributes(lines: list[str]) -> list[str]:
    """``q_ref, v_ref, a_ref: Reference ...`` under ``Attributes:``: one entry per name."""
    out: list[str] = []
    section = ""
    for i, line in enumerate(lines):
        if line.strip().endswith(":") and not line.startswith(" "):
            section = line.strip()
        match = _GROUPED.match(line) if section == "Attributes:" else None
        if not match:
            out.append(line)
            continue
        indent, names, text = match.groups()
        more = []
        for following in lines[i + 1 :]:
            if following.startswith(indent + " ") and following.strip():
                more.append(following)
            else:
                break
        for name in names.split(", ")[:-1]:
            out += [f"{indent}{name}: {text}", *more]
        out.append(f"{indent}{names.split(', ')[-1]}: {text}")
    return out


def _is_type_expression(text: str) -> bool:
    try:
        ast.parse(text.strip(), mode="eval")
    except SyntaxError:
        return False
    return True


def _prose_before_colon_is_not_a_type() -> None:
    """Napoleon reads "Dimension of z: n + 1" in a property docstring as "type: text".

    pinftc's docstrings give types in annotations, so a prefix that is not a Python
    expression stays part of the sentence.
    """
    from sphinx.ext.napoleon.docstring import GoogleDocstring

    original = GoogleDocstring._consume_inline_attribute
    if getattr(original, "_pinftc", False):
        return

    def consume(self: Any) -> tuple[str, list[str]]:
        kind, descs = original(self)
        if kind and not _is_type_expression(kind):
            first = f"{kind}: {descs[0]}" if descs else kind
            return "", [first, *descs[1:]]
        return kind, descs

    consume._pinftc = True  # type: ignore[attr-defined]
    GoogleDocstring._consume_inline_attribute = consume  # type: ignore[method-assign]


def _check_docstring(
    app: Sphinx, what: str, name: str, obj: Any, options: Any, lines: list[str]
) -> None:
    """A public pinftc name documented without a docstring is a warning (an error with -W)."""
    prefixes = tuple(app.config.pinftc_docs_checked_prefixes)
    if not name.startswith(prefixes) or any(p.startswith("_") for p in name.split(".")):
        return
    if what in ("module", "attribute", "property"):
        return
    if not any(line.strip() for line in lines):
        logger.warning(f"{what} {name} has no docstring", type="pinftc", subtype="docstring")


def _same_object(path: str) -> Any:
    """The Python object at a dotted path, or None."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _unbound(obj: Any) -> Any:
    """A classmethod or method as the one function object it wraps."""
    return getattr(obj, "__func__", obj)


def _resolve_relative(app: Sphinx, env: Any, node: Any, contnode: Any) -> Any:
    """Resolve a pinftc reference Sphinx missed, if it names a documented object.

    ``target`` is looked up as Python sees it from the reference's module and class (or as
    written); if that object is documented under another name (``pinftc.Result`` for
    ``pinftc.result.Result``), the reference points there.
    """
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"]
    if target.split(".")[0] in EXTERNAL or target in dir(builtins):
        return None
    module, cls = node.get("py:module"), node.get("py:class")
    candidates = [target]
    if module:
        if cls:
            candidates.insert(0, f"{module}.{cls}.{target}")
        candidates.insert(1 if cls else 0, f"{module}.{target}")
    # where the docstring was written: "pinftc/x.py:docstring of pinftc.x.Class.method"
    written = re.search(r"docstring of (pinftc[\w.]*)", str(node.source or ""))
    if written:
        parts = written.group(1).split(".")
        candidates += [".".join([*parts[:cut], target]) for cut in range(len(parts), 0, -1)]
    domain = env.get_domain("py")
    documented = getattr(app, "_pinftc_documented", None)
    if documented is None:
        documented = {}
        for full_name in list(domain.objects):
            obj = _same_object(full_name)
            if obj is not None and not isinstance(obj, (str, int, float, bool, type(None))):
                documented.setdefault(id(_unbound(obj)), full_name)
        app._pinftc_documented = documented  # type: ignore[attr-defined]
    from sphinx.util.nodes import make_refnode

    for candidate in candidates:
        if candidate in domain.objects:
            entry = domain.objects[candidate]
            return make_refnode(
                app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, candidate
            )
        obj = _same_object(candidate)
        if obj is None:
            continue
        full_name = documented.get(id(_unbound(obj)))
        if full_name is None:
            continue
        entry = domain.objects[full_name]
        return make_refnode(
            app.builder, node["refdoc"], entry.docname, entry.node_id, contnode, full_name
        )
    return None


def _ignore_external(app: Sphinx, env: Any, node: Any, contnode: Any) -> Any:
    resolved = _resolve_relative(app, env, node, contnode)
    if resolved is not None:
        return resolved
    target = node.get("reftarget", "")
    if node.get("refdomain") == "py" and (
        target.split(".")[0] in EXTERNAL or target in dir(builtins) or target == "None"
    ):
        # external: shown as code, not linked (offline build, no intersphinx)
        return contnode
    if node.get("refdomain") == "py" and any(
        p.startswith("_") and not p.startswith("__") for p in target.split(".")
    ):
        # pinftc's private modules are not documented on purpose: code, not a link
        return contnode
    return None


def undocumented_members() -> list[str]:
    """Public methods and properties of the public classes that have no docstring.

    autodoc leaves such members out silently; the build reports them instead.
    """
    import pinftc

    missing = []
    for name in public_names():
        cls = getattr(pinftc, name)
        if not inspect.isclass(cls):
            continue
        for member, value in vars(cls).items():
            if member.startswith("_"):
                continue
            func = value.fget if isinstance(value, property) else value
            func = getattr(func, "__func__", func)
            if not inspect.isfunction(func) or not func.__module__.startswith("pinftc"):
                continue
            if not inspect.getdoc(getattr(cls, member, None) or func):
                missing.append(f"pinftc.{name}.{member}")
    return missing


def _original_downloads(app: Sphinx) -> None:
    """The "Download" links give the example as in ``examples/``, without the preamble."""
    gallery = Path(app.srcdir) / "tutorials"
    for source in sorted((ROOT / "examples").glob("*.py")):
        copy = gallery / source.name
        if copy.exists():
            shutil.copyfile(source, copy)


def _check_every_name_documented(app: Sphinx, env: Any) -> None:
    domain = env.get_domain("py")
    for name in public_names():
        if f"pinftc.{name}" not in domain.objects:
            logger.warning(f"pinftc.{name} is not in the reference", type="pinftc")
    for name in undocumented_members():
        logger.warning(f"{name} has no docstring", type="pinftc", subtype="docstring")


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the checks and reference resolution."""
    _prose_before_colon_is_not_a_type()
    app.add_config_value("pinftc_docs_checked_prefixes", ("pinftc.",), "env")
    app.connect("autodoc-process-docstring", _prepare_docstring, priority=400)
    app.connect("autodoc-process-docstring", _check_docstring, priority=600)
    app.connect("missing-reference", _ignore_external)
    app.connect("env-check-consistency", _check_every_name_documented)
    app.connect("builder-inited", _original_downloads, priority=900)  # after sphinx-gallery
    return {"parallel_read_safe": True, "parallel_write_safe": True}
