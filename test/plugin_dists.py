"""Plugins for the tests, installed the way a user's would be, but into a
temporary folder on PYTHONPATH, never into the shared venv.

- ``install_template(tmp)``: ``examples/mhmr_plugin_template`` as ``pip install
  -e`` leaves it: its sources plus the metadata setuptools builds from its
  pyproject.toml (``egg_info``; the venv has no ``wheel`` for pip to build one).
- ``make_distribution(root, name, modules, entry_points)``: a minimal installed
  distribution (``<name>.dist-info`` with METADATA and entry_points.txt) and its
  modules, e.g. to install a deliberately broken plugin.
- ``with_paths(env, *paths)``: ``env`` with ``paths`` in front of PYTHONPATH, the
  way the CLI and every ROS node it starts find them.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TEMPLATE = REPO / "examples" / "mhmr_plugin_template"


def install_template(tmp: Path) -> Path:
    site = tmp / "mhmr_plugin_template"
    shutil.copytree(TEMPLATE, site, ignore=shutil.ignore_patterns("*.egg-info", "__pycache__", "build"))
    subprocess.run([sys.executable, "-c", "from setuptools import setup; setup()", "-q", "egg_info"],
                   cwd=site, check=True, capture_output=True, timeout=120)
    return site


def make_distribution(root: Path, name: str, modules: dict[str, str],
                      entry_points: dict[str, dict[str, str]]) -> Path:
    site = root / name
    site.mkdir(parents=True)
    for module, code in modules.items():
        (site / f"{module}.py").write_text(textwrap.dedent(code))
    info = site / f"{name.replace('-', '_')}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("".join(
        f"[{group}]\n" + "".join(f"{key} = {value}\n" for key, value in entries.items()) + "\n"
        for group, entries in entry_points.items()))
    return site


def with_paths(env: dict | None, *paths: Path) -> dict:
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = os.pathsep.join([*map(str, paths), *filter(None, [env.get("PYTHONPATH")])])
    return env


def mhmr(args: list[str], env: dict, timeout: float = 300.0) -> subprocess.CompletedProcess:
    """The real CLI (what scripts/mhmr execs), as a subprocess."""
    return subprocess.run([sys.executable, "-m", "mhmr_bringup.cli", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)
