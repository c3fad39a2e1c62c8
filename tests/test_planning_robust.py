"""Robust plans (``--friction-uncertainty P``): executable for any dry friction of the band
|C~(q) - C(q)| <= P C(q) of the plan's own model.

Independent evidence: the band's worst case at a sample is attained by scaling the dry
friction of one direction by 1 + P and the other by 1 - P (the force is monotone in each
magnitude), so the plan's forces are recomputed by the flat map with those scaled
polynomials (exact sign) on the dense grid, and the break-away at rest at start and goal in
both directions with (1 + P) C; the time-optimal plan fails the same check. Real solves on
a small open floor (dt 20 ms) and the built-in scenarios for the infeasibility certificate.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.cli import main
from drake_crane.flatness import flat_map
from drake_crane.friction import FrictionLaws, friction_laws
from drake_crane.files import load_plan
from drake_crane.planning import plan_trajectory
from drake_crane.planning.recheck import dense_samples, recheck
from drake_crane.scenario import load_scenario, scenario_from_text
from test_reliability_cli import OPEN_FLOOR

SCENARIO = scenario_from_text(OPEN_FLOOR)
P = 0.3
LIMITS = ("force_x", "force_y", "force_hoist")


@pytest.fixture(scope="module")
def plans():
    out = {}
    for p in (0.0, P):
        result = plan_trajectory(SCENARIO, "CM", seed=0, progress=None, friction_uncertainty=p)
        assert result.success, result.summary()
        out[p] = result
    return out


def _scaled(laws: FrictionLaws, k_pos: float, k_neg: float) -> FrictionLaws:
    """Every dry-friction function of ``laws`` scaled: C+ by k_pos, C- by k_neg."""
    axes = [a.with_dry(np.multiply(a.dry_pos, k_pos), np.multiply(a.dry_neg, k_neg)) for a in laws.axes]
    return FrictionLaws(laws.model, *axes)


def band_excess(scenario, plan, p: float, sub: int = 20) -> float:
    """Largest force-limit excess [N] over the band's extreme frictions, on a dense grid
    (exact sign) and at rest at start and goal (break-away both ways with (1 + p) C)."""
    laws = friction_laws(scenario, plan.model)
    _, _, d = dense_samples(plan.t, plan.flat, plan.snap, sub)
    lim = scenario.limits
    worst = -np.inf
    for k_pos, k_neg in ((1 + p, max(0.0, 1 - p)), (max(0.0, 1 - p), 1 + p)):
        forces = flat_map(scenario.crane, _scaled(laws, k_pos, k_neg), d, smooth=False).forces
        for a, name in enumerate(LIMITS):
            lo, hi = getattr(lim, name)
            worst = max(worst, float(np.max(forces[..., a] - hi)), float(np.max(lo - forces[..., a])))
    for point in (scenario.start, scenario.goal):
        held = flat_map(scenario.crane, laws, np.array([[point[0], 0, 0, 0, 0], [point[1], 0, 0, 0, 0],
                                                         [point[2], 0, 0, 0, 0]], float), smooth=False)
        base = held.forces - held.friction
        for a, (law, q, name) in enumerate(zip(laws.axes, (held.state[0], held.state[2], held.state[4]), LIMITS)):
            c_pos, c_neg = law.dry_bounds(q)
            lo, hi = getattr(lim, name)
            worst = max(worst, float(base[a] + (1 + p) * c_pos - hi), float(lo - (base[a] - (1 + p) * c_neg)))
    return worst


def test_robust_plan_holds_the_band_and_costs_time(plans):
    nominal, robust = plans[0.0], plans[P]
    assert band_excess(SCENARIO, robust.plan, P) <= 2e-3  # the planner's back-off; the re-check's tol is 8 mN
    assert band_excess(SCENARIO, nominal.plan, P) > 0.3  # the time-optimal plan rides the limits
    assert band_excess(SCENARIO, nominal.plan, 0.0) <= 2e-3
    # The re-check verifies the same band and reports the robust slack per axis.
    names = [c.name for c in robust.recheck.checks]
    assert [f"band_{n}" for n in LIMITS] == [n for n in names if n.startswith("band_")]
    assert robust.recheck.passed and "worst robust force slack: x" in robust.recheck.summary()
    assert not any(n.startswith("band_") for n in [c.name for c in nominal.recheck.checks])
    # A wider band than planned fails the band rows (the re-check can fail).
    p = robust.plan
    wider = recheck(SCENARIO, p.model, p.t, p.flat, p.snap, friction_uncertainty=P + 0.1)
    assert not wider.passed and any(not c.ok for c in wider.checks if c.name.startswith("band_"))
    assert robust.T > nominal.T * 1.02  # the price of robustness


def test_friction_uncertainty_round_trips_through_the_plan_file(tmp_path, capsys):
    path = tmp_path / "open_floor.yaml"
    path.write_text(OPEN_FLOOR)
    out = tmp_path / "plan.npz"
    assert main(["plan", str(path), "-o", str(out), "--quiet", "--friction-uncertainty", "0.2"]) == 0
    text = capsys.readouterr().out
    assert "friction uncertainty = 0.2" in text and "dry-friction band +-20%" in text
    plan = load_plan(out)
    assert float(plan.extras["friction_uncertainty"]) == 0.2
    assert band_excess(SCENARIO, plan, 0.2) <= 2e-3


def test_infeasible_band_exits_1_before_any_guess_or_solve(tmp_path, capsys, monkeypatch):
    import drake_crane.planning.guess_stage as guess_stage

    def never(*_, **__):
        raise AssertionError("the initial guess must not be computed for an infeasible band")

    monkeypatch.setattr(guess_stage, "make_initial_guess", never)
    for name in ("three_obstacles", "hoist_over"):
        out = tmp_path / f"{name}.npz"
        assert main(["plan", name, "-o", str(out), "--friction-uncertainty", "0.5"]) == 1
        err = capsys.readouterr().err
        assert "x axis" in err and "x_t = 0.07" in err and "8.09 N" in err and "7.998 N" in err, err
        assert "limits.force_x = [-8.0, 8.0]" in err and "0.48" in err, err  # the largest P it carries
        assert not out.exists()
    # The certificate is exact: P just below the bound passes the pre-check.
    from drake_crane.planning.evaluator import PathEvaluator, PathSpec
    from drake_crane.planning.precheck import band_violations, boundary_violations
    s = load_scenario("hoist_over")
    laws = friction_laws(s, "CM")
    assert band_violations(s, laws, PathSpec(friction_uncertainty=0.48)) == []
    assert boundary_violations(PathEvaluator(s, laws, 2e-3, PathSpec(friction_uncertainty=0.48))) == []
    assert band_violations(s, laws, PathSpec(friction_uncertainty=0.49)) != []


@pytest.mark.parametrize("value", ["-0.1", "1.5", "nan", "inf"])
def test_bad_friction_uncertainty_exits_2_and_writes_nothing(tmp_path, capsys, value):
    out = tmp_path / "p.npz"
    assert main(["plan", "hoist_over", "-o", str(out), f"--friction-uncertainty={value}"]) == 2
    err = capsys.readouterr().err
    assert "--friction-uncertainty" in err and "[0, 1.5)" in err, err
    assert not out.exists()
    with pytest.raises(ValueError, match="friction_uncertainty"):
        plan_trajectory(SCENARIO, "CM", friction_uncertainty=float(value))


@pytest.mark.parametrize("p", [0.0, P])
def test_hoist_over_plan_keeps_the_payload_in_its_plane(planned, p):
    """hoist_over's start and goal share y and its wall spans the trolley's whole y range: the
    CM plan over the wall moves the payload in the plane y = const, and so does the band plan
    (P = 0.3). Both fine stages are Newton solves (the exact Hessian, convexified on the band
    plan), converged. Measured on the dense grid: 0.008 mm and 8e-7 mm for the nominal plan on two
    machines, 1e-4 mm for the band plan. The band plan's earlier L-BFGS fine stage left 0.25 mm
    and 1.31 mm on those machines (docs/BENCHMARKS.md, "The quasi-Newton fine stages' tail")."""
    scenario = load_scenario("hoist_over")
    assert scenario.start[1] == scenario.goal[1]
    plan = planned("hoist_over", "CM", p)
    _, _, d = dense_samples(plan.t, plan.flat, plan.snap, 10)
    assert np.max(np.abs(d[..., 1, 0] - scenario.start[1])) < 1e-3
