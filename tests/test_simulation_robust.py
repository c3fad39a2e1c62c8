"""Robust plans in closed loop: a CM plan made with ``friction_uncertainty = 0.3``, run with
the default gains on cranes whose dry friction is anywhere within +-30 % of the model's,
never collides and comes to rest; the time-optimal plan collides on the same cranes.

Coming to rest: with the paper's PI an axis that stuck short of the reference creeps the
last fraction of a millimetre after the 3 s window on some band corners (docs/SIMULATION.md,
"Coming to rest"), so the paper's PI must end at rest or creeping within 1 mm of the goal
reference, and with the 1 mm integrator hold (``rest_hold``) at rest.

The cranes: the simulator's seeded perturbations (``--friction-variation v --seed s``,
random smooth profiles) at variations and seeds the study does not use, and band shapes of
another family: every dry function scaled by a constant near 1 +- 0.3, different per
axis and direction (drawn from a seeded generator here). Default run: ``hoist_over``
(the session's cached plans); ``pytest -m slow``: both shared scenarios, more cranes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drake_crane.scenario import load_scenario
from drake_crane.simulation import simulate_plan
from drake_crane.simulation.friction_law import SimAxisFriction, SimFrictionLaws
from drake_crane.simulation.uncertainty import simulator_friction

P = 0.3


def constant_band(scenario, factors) -> SimFrictionLaws:
    """The nominal CM friction with C+ and C- of each axis scaled by constants (k+, k-)."""
    nominal = simulator_friction(scenario, 0.0)
    return SimFrictionLaws(*(SimAxisFriction(a.viscous_pos, a.viscous_neg,
                                             replace(a.dry_pos, variation=1.0, shape=(kp - 1.0,)),
                                             replace(a.dry_neg, variation=1.0, shape=(kn - 1.0,)))
                             for a, (kp, kn) in zip(nominal.axes, factors)))


def cranes(count: int, seed: int):
    """(label, simulate_plan keyword arguments) of ``count`` cranes inside the +-30 % band."""
    rng = np.random.default_rng(seed)
    out = [("all dry friction +30 %", {"factors": [(1 + P, 1 + P)] * 3}),
           ("all dry friction -30 %", {"factors": [(1 - P, 1 - P)] * 3})]
    for _ in range(count):
        factors = [tuple(1 + rng.choice([-1, 1]) * rng.uniform(0.2, P) for _ in range(2)) for _ in range(3)]
        out.append((f"constants {np.round(factors, 3).tolist()}", {"factors": factors}))
        v, s = float(rng.uniform(0.05, P)), int(rng.integers(1000, 10 ** 6))
        out.append((f"variation {v:.3f} seed {s}", {"friction_variation": v, "seed": s}))
    return out


def run(scenario, plan, case: dict, **options):
    case = dict(case, **options)
    if "factors" in case:
        case["friction"] = constant_band(scenario, case.pop("factors"))
    return simulate_plan(scenario, plan, **case).metrics


def check_robust(name: str, planned, count: int, seed: int) -> None:
    scenario = load_scenario(name)
    robust = planned(name, "CM", P)
    assert float(robust.extras["friction_uncertainty"]) == P
    failures = []
    for label, case in cranes(count, seed):
        m = run(scenario, robust, case)
        rest = m["rest"]
        off = max(abs(a["final_error"]) for a in rest["axes"].values())
        if m["collisions"]["any"] or rest["state"] not in ("at rest", "creeping") or off > 1e-3:
            failures.append(f"{label}: collision {m['collisions']['any']}, {rest['state']} {off * 1000:.2f} mm "
                            f"off, max tracking error {m['tracking']['max'] * 1000:.1f} mm")
        held = run(scenario, robust, case, rest_hold=1e-3)
        if held["collisions"]["any"] or held["rest"]["state"] != "at rest":
            failures.append(f"{label}, 1 mm hold: collision {held['collisions']['any']}, {held['rest']['state']}")
    assert not failures, "\n".join(failures)
    # The same cranes put the time-optimal plan into the obstacles: the cases have teeth.
    nominal = planned(name, "CM")
    hits = sum(run(scenario, nominal, case)["collisions"]["any"] for _, case in cranes(count, seed)[:4])
    assert hits >= 1


def test_robust_plan_is_collision_free_and_comes_to_rest_in_the_band(planned):
    check_robust("hoist_over", planned, count=3, seed=2026)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hoist_over", "three_obstacles"])
def test_robust_plans_on_many_cranes_in_the_band(planned, name):
    check_robust(name, planned, count=10, seed=77)
