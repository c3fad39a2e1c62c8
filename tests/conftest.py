"""Shared pytest configuration and fixtures.

Hypothesis profiles (select with the environment variable ``HYPOTHESIS_PROFILE``):

* ``ci`` (default): few examples per property, no deadline, derandomized (the same examples
  on every machine and every run, so a pass here is a pass on a user's machine) -- keeps the
  default run fast.
* ``slow``: many more examples, for a thorough run, e.g.
  ``HYPOTHESIS_PROFILE=slow pytest -m "slow or not slow"``.
* ``dev``: a handful of examples, for quick local iteration.

Keep this file small: it is shared by every test module.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("ci", max_examples=8, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=3, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("slow", max_examples=200, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# A shell that starts pytest in the background (``nohup pytest &``, some CI runners) hands it
# SIGINT ignored, and every process it starts inherits that: the Ctrl-C tests (the planner's
# own and the commands' in subprocesses) would then see no Ctrl-C. They test what a user
# at a terminal gets, so the run puts Python's own handler back, as an interactive start has.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPO = Path(__file__).resolve().parents[1]
SHARED_SCENARIOS = REPO.parent / "shared" / "scenarios"


@pytest.fixture(scope="session")
def shared_scenarios_dir() -> Path:
    """``<repo>/../shared/scenarios``; skips the test when the shared folder is absent."""
    if not SHARED_SCENARIOS.is_dir():
        pytest.skip(f"shared scenario folder not found at {SHARED_SCENARIOS} "
                    "(only present in the project workspace)")
    return SHARED_SCENARIOS


@pytest.fixture(scope="session")
def three_obstacles():
    """The built-in ``three_obstacles`` scenario (validated)."""
    from drake_crane.scenario import load_scenario
    return load_scenario("three_obstacles")


@pytest.fixture(scope="session")
def planned():
    """``planned(name, model)``: a verified plan of a built-in scenario, solved once per session."""
    from plan_cache import solved_plan

    return solved_plan


class PlanningStarted(AssertionError):
    """Raised by the expensive planning steps where a test expects them never to run."""


@pytest.fixture()
def no_planning(monkeypatch):
    """Make the RRT* guess and every NLP solve raise: the test proves that a rejection comes
    before any planning (instead of a wall-clock bound, which a loaded machine breaks)."""
    from drake_crane.planning import guess_stage, problem

    def started(*args, **kwargs):
        raise PlanningStarted("the expensive planning path was entered")

    monkeypatch.setattr(guess_stage, "make_initial_guess", started)
    monkeypatch.setattr(problem.TrajectoryProblem, "solve", started)
