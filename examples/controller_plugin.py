"""A controller from another package: the plugin example, run by name next to computed torque.

A package adds controllers to pinftc by declaring
:class:`pinftc.Controller` subclasses in the entry-point group
``pinftc.controllers``. examples/plugin_package is a complete one: ``my_pd.py`` holds
``PDGravity`` (τ = Ĝ(q) − K_p e1 − K_d e2, its gains class with defaults and a search
space) and ``pyproject.toml`` declares it::

    [project.entry-points."pinftc.controllers"]
    my_pd = "my_pd:PDGravity"

Install it and the name works everywhere a controller name does::

    pip install examples/plugin_package
    pinftc run paper-two-link --controller my_pd --controller ctc
    pinftc tune paper-two-link --controller my_pd --out tune-my-pd

and ``[controllers.my_pd]`` in a scenario file, ``controllers = ["my_pd"]`` in a campaign
file (each worker process imports it by name too), ``pinftc.make_controller("my_pd",
arm)``. Its gains: the class's defaults, or ``default()`` if the gains class has one;
``pinftc tune`` searches its ``search_space``. pinftc imports the package only when its name
is asked for (an entry point runs code: naming it is the opt-in); one that fails to import
stops with one line naming the entry point, its package and the error (exit code 2). A
plugin may not take a built-in name: the built-in wins, with a warning.

So that the example runs without installing anything, it writes what ``pip install`` would
(the package's ``.dist-info`` metadata, with its ``entry_points.txt``) into a temporary
folder on ``sys.path``; from there on pinftc finds the plugin as it finds an installed one.

    python examples/controller_plugin.py
    python examples/controller_plugin.py --duration 2
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

import pinftc
from pinftc.controllers import registry

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

PACKAGE = Path(__file__).resolve().parent / "plugin_package"


def install_metadata(folder: Path) -> dict[str, str]:
    """Write the plugin's ``.dist-info`` (what ``pip install`` writes) into ``folder``."""
    project = tomllib.loads((PACKAGE / "pyproject.toml").read_text())["project"]
    points = project["entry-points"][registry.ENTRY_POINT_GROUP]
    info = folder / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n"
    )
    lines = [f"{name} = {value}" for name, value in points.items()]
    (info / "entry_points.txt").write_text(
        f"[{registry.ENTRY_POINT_GROUP}]\n" + "\n".join(lines) + "\n"
    )
    return dict(points)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as site:
        points = install_metadata(Path(site))
        saved = list(sys.path)
        sys.path[:0] = [site, str(PACKAGE)]  # the metadata and the module, as once installed
        try:
            run(points, args.duration)
        finally:
            sys.path[:] = saved


def run(points: dict[str, str], duration: float) -> None:
    """List the names, then run the plugin and computed torque by name."""
    for name, value in points.items():
        print(f"entry point {name} = {value}")
    # Listing reads the metadata only: the plugin's module is not imported yet.
    print(f"controller names: {', '.join(registry.controller_names())}")
    print(f"my_pd imported before it is named: {'my_pd' in sys.modules}")

    scenario = pinftc.default_scenario("two_link", duration=duration)
    print(f"{'controller':<8}  {'rms e1 [rad]':>12}  {'peak |tau| [N m]':>16}  gains")
    for name in ("my_pd", "ctc"):
        result = pinftc.simulate(scenario, name)  # by name: a plugin like a built-in
        rms = result.metrics()["rms_e1"]
        peak = float(np.abs(result.tau).max())
        gains = result.controller["gains"]
        print(f"{name:<8}  {rms:>12.3e}  {peak:>16.1f}  {gains}")
    print(f"label of my_pd: {registry.controller_class('my_pd').label}")


if __name__ == "__main__":
    main()
