"""Cluttered layouts: the complete reachability check and the adaptive guess stage.

Independent evidence: the "no path" certificate is compared with a 3-D voxel flood fill of
the hanging-rope workspace that knows nothing of the top-slice argument; every plan is judged
by the dense re-check; the narrowest slot is measured against the margin by hand.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from hypothesis import given, strategies as st
from scipy import ndimage

from drake_crane.cli import main
from drake_crane.errors import PlanningFailed
from drake_crane.friction import DEFAULT_V_EPS, friction_laws
from drake_crane.planning import guess_stage, plan_trajectory
from drake_crane.planning.guess_path import GuessFailed, hanging_clearance
from drake_crane.planning.initial_guess import guess_violations, make_initial_guess
from drake_crane.planning.reachability import check_reachability, no_path_message, require_path
from drake_crane.scenario import Box, load_scenario
from layouts import LAYOUTS, beams, pocket, slot, write

MARGIN = 0.01  # the shared scenarios' safety margin [m]


# ------------------------------------------------------------------ the complete check
@pytest.mark.parametrize("width, reachable", [(0.015, False), (0.019, False), (0.0215, True), (0.04, True)])
def test_slot_is_open_exactly_when_wider_than_twice_the_margin(width, reachable):
    # A full-height wall: the hanging rope and payload need 2 x margin = 20 mm; the grid's
    # undecided band is +-0.7 mm of clearance (a 1 mm cell's half diagonal).
    assert check_reachability(slot(width)).reachable is reachable


def test_no_path_message_names_the_pair_the_gap_and_the_margin_that_opens_it():
    result = check_reachability(slot(0.015))
    text = no_path_message(result)
    assert "no collision-free payload path exists at safety_margin 10 mm" in text, text
    assert "wall_lower and wall_upper leave a 15.0 mm gap" in text and "need 20.0 mm" in text, text
    assert "1 mm grid" in text, text
    # The margin it proposes opens the way (certainly, on the conservative grid), and the
    # gap / 2 = 7.5 mm is the exact bound: above it (beyond the grid's 0.7 mm band) no path.
    assert 0.006 <= result.largest_margin <= 0.0075, result.largest_margin
    s = slot(0.015)
    opened = dataclasses.replace(s, planner=dataclasses.replace(s.planner, safety_margin=result.largest_margin))
    assert check_reachability(opened).reachable
    closed = dataclasses.replace(s, planner=dataclasses.replace(s.planner, safety_margin=0.0085))
    assert not check_reachability(closed).reachable


def test_a_closed_pocket_names_the_pocket_wall_and_the_bound():
    s = pocket(0.06)
    # Shut the pocket's mouth with a wall that leaves 12 mm to the lower pocket wall.
    lower = s.obstacles[0]
    mouth = Box(name="mouth", x=[0.24, 0.30], y=[lower.y[1] + 0.012, 0.60], z=[-0.75, -0.10])
    shut = dataclasses.replace(s, obstacles=s.obstacles + [mouth])
    with pytest.raises(PlanningFailed) as e:
        require_path(shut)
    assert "pocket_lower and mouth leave a 12.0 mm gap" in str(e.value), str(e.value)


def _voxel_flood_connected(scenario, h: float = 0.01) -> bool:
    """Independent 3-D evidence: voxels whose centre is free by more than their half diagonal
    (so the whole voxel is free, conservative), 26-connected, flood-filled from the start."""
    lim = scenario.limits
    axes = [np.arange(lo + h / 2, hi, h) for lo, hi in
            (lim.trolley_x, lim.trolley_y, (-lim.rope_length[1], -lim.rope_length[0]))]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    free = hanging_clearance(scenario, P) >= scenario.planner.safety_margin + h * np.sqrt(3) / 2
    labels, _ = ndimage.label(free, structure=np.ones((3, 3, 3), bool))
    idx = [tuple(int(np.argmin(np.abs(a - p[i]))) for i, a in enumerate(axes)) for p in (scenario.start, scenario.goal)]
    a, b = labels[idx[0]], labels[idx[1]]
    return bool(a and a == b)


@given(st.floats(-0.45, -0.10), st.lists(st.tuples(st.floats(0.12, 0.38), st.floats(0.0, 0.6), st.floats(0.01, 0.10),
                                                   st.floats(0.05, 0.4), st.floats(-0.45, -0.10)), max_size=4))
def test_no_path_is_said_only_where_a_3d_voxel_flood_finds_none(top, walls):
    # A wall across the whole cell of random height (hoistable or not) and random walls, tall
    # or low; whenever the 3-D conservative flood fill connects start and goal, the check
    # must not answer "no path".
    s = load_scenario("hoist_over")
    boxes = [Box(name="across", x=[0.24, 0.27], y=[0.0, 0.6], z=[-0.75, top])]
    boxes += [Box(name=f"w{k}", x=[x, x + t], y=[y, min(0.6, y + w)], z=[-0.75, top])
              for k, (x, y, t, w, top) in enumerate(walls)]
    s = dataclasses.replace(s, obstacles=boxes, start=[0.05, 0.30, -0.30], goal=[0.45, 0.30, -0.30])
    if _voxel_flood_connected(s):
        assert check_reachability(s).reachable


def test_low_walls_are_hoisted_over_and_hanging_beams_are_not():
    assert check_reachability(load_scenario("hoist_over")).reachable  # its wall's top is 0.21 m below
    assert check_reachability(beams(0.06)).reachable  # over the low wall, between the beams
    assert not check_reachability(beams(0.015)).reachable  # the rope cannot pass through a beam


def test_no_path_slot_exits_1_at_once_and_writes_nothing(tmp_path, capsys, no_planning):
    # no_planning: the answer comes before any RRT* or solve.
    path = write(slot(0.015), tmp_path / "slot.yaml")
    out = tmp_path / "plan.npz"
    began = time.perf_counter()
    assert main(["plan", path, "-o", str(out)]) == 1
    assert time.perf_counter() - began < 30.0
    err = capsys.readouterr().err
    assert "no collision-free payload path exists" in err and "15.0 mm gap" in err, err
    assert not out.exists()


# ------------------------------------------------------------------ the guess stage
def test_the_first_attempt_is_the_old_guess():
    # The easy cases must not pay: the stage's guess is the one make_initial_guess always made.
    s = load_scenario("hoist_over")
    laws = friction_laws(s, "CM")
    old = make_initial_guess(s, laws, seed=0)
    new = guess_stage.find_guess(s, laws, seed=0)
    assert new.T == old.T and np.array_equal(new.waypoints, old.waypoints)


def test_a_failed_search_on_a_reachable_layout_says_a_path_exists(monkeypatch):
    # Without the retries the first search fails on the 6 cm slot; the answer is then not
    # "no path" but "a path exists, the search failed", with what to try.
    monkeypatch.setattr(guess_stage, "RETRIES", ())
    s = slot(0.06)
    with pytest.raises(GuessFailed) as e:
        guess_stage.find_guess(s, friction_laws(s, "CM"), seed=0)
    text = str(e.value)
    assert "a collision-free hanging-rope payload path exists at safety_margin 10 mm" in text, text
    assert "30.2 mm of clearance" in text and "try another --seed" in text, text


def test_the_retries_find_a_guess_through_a_6cm_slot():
    # The first attempt (RRT*, margin + 20 mm) fails here (the test above); a retry must
    # find a guess whose moving rope stays out of the boxes and at most 5 mm into the margin.
    s = slot(0.06)
    laws = friction_laws(s, "CM")
    guess = guess_stage.find_guess(s, laws, seed=0)
    v = guess_violations(s, laws, guess, v_eps=DEFAULT_V_EPS, clearance_slack=-0.005)
    assert max(v.values()) <= 0.0, v


def test_a_goal_in_a_6cm_pocket_is_planned_and_verified():
    # The first attempt fails (its 30 mm clearance does not fit a 60 mm pocket); a retry's
    # guess, then the NLP; the dense re-check (exact rope segment) judges the plan.
    result = plan_trajectory(pocket(0.06), "CM", seed=0, progress=None)
    assert result.success and result.recheck.passed, result.summary()
    rows = [c for c in result.recheck.checks if c.name.startswith("clearance[")]
    assert len(rows) == 2 and all(c.ok for c in rows), result.summary()


@pytest.mark.slow
@pytest.mark.parametrize("name", list(LAYOUTS))
@pytest.mark.parametrize("model, seed", [("CM", 0), ("CM", 1), ("NFM", 2)])
def test_every_feasible_layout_is_planned_and_verified(name, model, seed):
    result = plan_trajectory(LAYOUTS[name](), model, seed=seed, progress=None)
    assert result.success and result.recheck.passed, result.summary()
