"""The package face: ``import drake_crane`` gives the public API (imported on first use),
``__version__``, ``drake-crane --version`` and ``drake-crane scenarios``."""

from __future__ import annotations

import subprocess
import sys
from importlib import metadata

import pytest

import drake_crane
from drake_crane.cli import main
from drake_crane.scenario import builtin_scenarios


def test_version_is_the_installed_distributions():
    assert drake_crane.__version__ == metadata.version("drake-crane") != "unknown"


def test_cli_version(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"drake-crane {metadata.version('drake-crane')}"


@pytest.mark.parametrize("name", [n for n in drake_crane.__all__ if n != "__version__"])
def test_every_public_name_resolves_and_is_documented(name):
    obj = getattr(drake_crane, name)
    assert obj.__doc__ and obj.__doc__.strip(), name
    assert name in dir(drake_crane)


def test_the_face_names_the_entry_points():
    for name in ("load_scenario", "plan_trajectory", "simulate_plan", "export", "study_scenario", "run_sweep"):
        assert callable(getattr(drake_crane, name))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        drake_crane.nope  # noqa: B018


def test_importing_a_foundation_module_loads_no_higher_layer():
    """The API is lazy: ``import drake_crane.scenario`` must not pull in planning, simulation,
    the study or the viewer through the package's ``__init__``."""
    code = ("import sys, drake_crane.scenario; "
            "print(sorted(m for m in sys.modules if m.split('.')[:2] and m.startswith('drake_crane.') "
            "and m.split('.')[1] in ('planning', 'simulation', 'study', 'visualization', 'identification')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_scenarios_lists_each_builtin_on_one_line(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_scenarios()
    assert all("->" in line and "obstacles:" in line for line in lines)
    assert "wall_a, wall_b, block_c" in lines[builtin_scenarios().index("three_obstacles")]
