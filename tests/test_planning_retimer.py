"""Path-velocity retiming (``planning/retimer.py``, ``planning/rate_ramp.py``): a retimed plan is
the base plan's path at the new rate (positions equal, derivatives scaled by rho^k) and
passes the dense re-check; a rate ramp starts on the reference in effect and ends exactly on
the retimed base plan; the retimer keeps full speed without a bias and slows down with one
until the planned force plus the bias fits the limits; a slow-down that a slower run would
carry past the end of the rail returns to full speed before it; in the closed loop the
retimed run stays within the limits and ends at the goal."""

from __future__ import annotations

import numpy as np
import pytest

from drake_crane.flatness import flat_map
from drake_crane.friction import friction_laws
from drake_crane.planning.path_lag import PathLag, axis_deviation, rate_cap
from drake_crane.planning.rate_ramp import RateRamp, ramp_trajectory
from drake_crane.planning.rate_ramp import retimed_arrays
from drake_crane.planning.retime_plans import check_retimed, plan_of, retimed_plan
from drake_crane.planning.retimer import RetimeOptions, Retimer
from drake_crane.planning.recheck import dense_samples
from drake_crane.scenario import load_scenario

SCENARIO = load_scenario("hoist_over")


@pytest.fixture(scope="module")
def base(planned):
    return planned("hoist_over", "CM")


def _scaled(base, tau0, rho, t):
    """The base plan's derivatives at tau0 + rho t, each order k times rho^k."""
    return base.derivatives_at(tau0 + rho * t) * rho ** np.arange(5)


def _relative_error(plan, base, tau0, rho, t0=0.0):
    """The largest relative difference of ``plan``'s derivatives from t0 on (position to jerk
    on a dense grid, the snap, which jumps at knots, at its pieces' midpoints) from the base's
    at tau0 + rho (t - t0) scaled by rho^k."""
    t = np.linspace(t0, plan.duration, 1001)
    got, want = plan.derivatives_at(t)[..., :4], _scaled(base, tau0, rho, t - t0)[..., :4]
    mid = 0.5 * (plan.t[1:] + plan.t[:-1])
    mid = mid[mid > t0]
    got_s, want_s = plan.derivatives_at(mid)[..., 4], _scaled(base, tau0, rho, mid - t0)[..., 4]
    return max(np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want))),
               np.max(np.abs(got_s - want_s) / np.maximum(1.0, np.abs(want_s))))


@pytest.mark.parametrize("rho", [1.0, 0.7, 0.5])
def test_a_retimed_plan_is_the_base_path_at_the_rate(base, rho):
    for tau0 in (0.0, float(base.t[37]), 1.2345):  # at the start, on a knot, inside a piece
        plan = retimed_plan(SCENARIO, base, tau0, rho)
        t = np.linspace(0.0, plan.duration, 1001)
        assert np.max(np.abs(plan.derivatives_at(t)[..., 0] - _scaled(base, tau0, rho, t)[..., 0])) < 1e-9
        assert _relative_error(plan, base, tau0, rho) < 1e-9
        assert plan.duration == pytest.approx((base.duration - tau0) / rho, abs=1e-12)


@pytest.mark.parametrize("rho", [0.9, 0.6])
def test_a_retimed_plan_passes_the_dense_recheck_from_its_own_start(base, rho):
    plan = retimed_plan(SCENARIO, base, 1.2345, rho)
    spacing = float(np.max(np.diff(base.t)))
    report = check_retimed(SCENARIO, plan, spacing / 0.5)
    assert report.passed, report.summary()
    start = report.worst("start_state")
    assert start.ok and np.allclose(plan.states[0], flat_map(SCENARIO.crane, friction_laws(SCENARIO, "CM"),
                                                           plan.derivatives_at(np.array([0.0]))).state[0])
    # The spacing row is a real verdict: pieces longer than allowed fail it.
    assert not check_retimed(SCENARIO, plan, 0.9 * spacing / rho).worst("knot_spacing").ok


def test_a_rate_ramp_starts_on_the_reference_and_ends_on_the_retimed_base(base):
    tau0, W = 0.8, 1.0
    ramp = RateRamp(2.0, tau0, 1.0, 0.9, W)
    # The clock's derivatives are those of its own position (central differences).
    dt, e = np.linspace(0.05, 0.95, 7), 1e-5
    d = ramp.derivatives(dt)
    for k in range(3):
        numeric = (ramp.derivatives(dt + e)[k] - ramp.derivatives(dt - e)[k]) / (2 * e)
        assert np.allclose(numeric, d[k + 1], rtol=1e-5, atol=1e-6)
    s_end, rate_end = ramp.at(2.0 + W)
    assert rate_end == 0.9 and s_end == pytest.approx(tau0 + W * (1.0 + 0.9) / 2, abs=1e-12)
    start = base.derivatives_at(np.array(tau0))[:, :4]
    spacing = float(np.max(np.diff(base.t)))
    traj = ramp_trajectory(base, ramp, start, int(np.ceil(W / spacing)), retimed_arrays(base, s_end, 0.9))
    plan = plan_of(SCENARIO, base, traj)
    assert np.max(np.abs(plan.flat[0].reshape(3, 4) - start)) < 1e-12
    assert _relative_error(plan, base, s_end, 0.9, t0=W) < 1e-9
    # In the ramp the payload stays near the composed path r(s(t)).
    t = np.linspace(0.0, W, 200)
    assert np.max(np.abs(plan.derivatives_at(t)[..., 0] - base.derivatives_at(ramp.derivatives(t)[0])[..., 0])) < 1e-3
    report = check_retimed(SCENARIO, plan, spacing / 0.5)
    assert report.worst("knot_continuity").ok and report.worst("rest_goal").ok


def _on_plan(plan, t):
    """The crane state on ``plan`` at its time ``t`` [s] (the flat map of its payload there)."""
    return flat_map(SCENARIO.crane, friction_laws(SCENARIO, "CM"), plan.derivatives_at(np.array(float(t))),
                    smooth=False).state


def test_without_a_bias_the_retimer_keeps_full_speed(base):
    retimer = Retimer(SCENARIO, base)
    for t in np.arange(0.1, base.duration - 0.1, 0.1):
        retimer.set_force_bias(np.zeros(3), t - 0.1)
        assert retimer(_on_plan(base, t), t) is None
    assert retimer.rho == 1.0 and retimer.retimes == 0 and retimer.failures == 0
    assert all(r.status == "kept" for r in retimer.results)
    assert retimer.tau_at(1.5) == pytest.approx(1.5)


def test_with_a_bias_the_retimer_slows_until_the_force_plus_bias_fits(base):
    """A bias of 1.1 N on x (the PI holds the crane against more friction than the model's):
    the retimer steps the rate down, at most ``max_step`` a call, until the rest of the base
    plan retimed by it plus the bias (and the backoff) is within the force limits on the dense
    flat map; then it stays."""
    options = RetimeOptions(transitions=())
    retimer = Retimer(SCENARIO, base, options)
    bias = np.array([1.1, 0.0, 0.0])
    rates, plans = [], []
    for k in range(1, 12):
        t = 0.1 * k
        retimer.set_force_bias(bias, t - 0.1)
        plan = retimer(_on_plan(retimer.current, t - retimer.current_start), t)
        rates.append(retimer.rho)
        if plan is not None:
            plans.append((t, plan))
    assert np.all(np.diff([1.0] + rates) >= -options.max_step - 1e-12) and rates[-1] < 1.0
    assert rates[-1] == rates[-2]  # it settled
    t, plan = plans[-1]
    assert plan.extras["initial_state"] is not None
    lower, upper = SCENARIO.limits.force_bounds()
    _, _, d = dense_samples(plan.t, plan.flat, plan.snap, 10)
    forces = flat_map(SCENARIO.crane, friction_laws(SCENARIO, "CM"), d, smooth=False).forces
    tol = 1e-3 * np.maximum(np.abs(lower), np.abs(upper))
    assert np.all(forces + bias <= upper + tol) and np.all(forces + bias >= lower - tol)
    # One grid step faster would not fit.
    faster = retimed_plan(SCENARIO, base, retimer.results[-1].tau0, rates[-1] + options.grid)
    _, _, d = dense_samples(faster.t, faster.flat, faster.snap, 10)
    forces = flat_map(SCENARIO.crane, friction_laws(SCENARIO, "CM"), d, smooth=False).forces
    assert np.max(forces[..., 0] + bias[0] + options.backoff - upper[0]) > 0.0


def test_the_rate_search_is_the_first_rate_on_the_grid_whose_forces_fit(base):
    """choose_rate tries each rate first on the samples where the rate before went furthest
    beyond the limits; its answer is the plain search's: the first candidate, fastest first,
    whose forces on all the samples are within the limits (the slowest if none is)."""
    retimer = Retimer(SCENARIO, base)
    opt, checked = retimer.options, 0
    for bias_x in (0.0, 0.8, 1.6, 3.0, -2.0):
        retimer.set_force_bias(np.array([bias_x, 0.4 * bias_x, 0.0]), 0.0)
        for tau0 in (0.3, 1.2345, 2.0):
            for rate in (1.0, 0.7, 0.3):
                hi, lo = min(1.0, rate + opt.max_step), max(opt.rho_min, rate - opt.max_step)
                candidates = np.round(np.arange(round(hi / opt.grid), round(lo / opt.grid) - 1, -1) * opt.grid, 12)
                _, d = retimer._samples(tau0)
                margin = retimer._margin()
                want = next((float(r) for r in candidates if np.max(retimer.beyond(d, r, margin)) <= 0.0), candidates[-1])
                assert retimer.choose_rate(tau0, rate) == want
                checked += want < candidates[0]  # a search that went past the first rate
    assert checked >= 5


@pytest.mark.parametrize("bias_x, jump_bias, jumps", [(3.0, 2.0, True), (1.5, 2.0, False), (3.0, float("inf"), False)])
def test_a_large_bias_slows_down_at_once_where_no_ramp_fits(base, bias_x, jump_bias, jumps):
    """Ramps too short to pass the re-check (0.02 s for a change of rate of up to 0.5): with a
    bias over ``jump_bias`` the retimer takes the slower rate at once (the plan starts at the
    base's position there with its velocity times rho, and passes the re-check); below it, or
    with ``jump_bias`` infinite, the plan in effect stays."""
    retimer = Retimer(SCENARIO, base, RetimeOptions(transitions=(0.02,), jump_bias=jump_bias))
    retimer.set_force_bias(np.array([bias_x, 0.0, 0.0]), 0.4)
    plan = retimer(_on_plan(base, 0.5), 0.5)
    if not jumps:
        assert plan is None and retimer.rho == 1.0 and retimer.results[-1].status == "failed"
        return
    rho = retimer.rho
    assert plan is not None and rho < 1.0 and retimer.results[-1].status == "retimed"
    want = base.derivatives_at(np.array(0.5))[:, :2] * np.array([1.0, rho])
    assert np.max(np.abs(plan.derivatives_at(np.array(0.0))[:, :2] - want)) < 1e-9
    assert check_retimed(SCENARIO, plan, float(np.max(np.diff(base.t))) / retimer.options.rho_min).passed
    assert retimer.tau_at(0.5 + 1.0) == pytest.approx(0.5 + rho * 1.0)


def test_the_path_lag_is_how_far_back_on_the_path_the_payload_is(base):
    """A crane on the plan 0.3 s behind the clock trails it by 0.3 s (to the path's sampling);
    on the clock's point, or within ``distance`` of it, by nothing; beyond the window the lag
    is the window's."""
    lag = PathLag(base, window=2.0, distance=0.005)
    assert lag(_on_plan(base, 1.2), 1.5) == pytest.approx(0.3, abs=0.011)
    assert lag(_on_plan(base, 1.5), 1.5) == 0.0
    assert PathLag(base, window=0.2)(_on_plan(base, 0.9), 1.5) == pytest.approx(0.2, abs=0.011)
    assert rate_cap(0.01, 0.02, 0.1, 0.1) == 1.0 and rate_cap(0.07, 0.02, 0.1, 0.1) == pytest.approx(0.55)
    assert rate_cap(1.0, 0.02, 0.1, 0.1) == 0.1 and rate_cap(5.0, float("inf"), 0.1, 0.1) == 1.0
    state = _on_plan(base, 1.5)
    state[2] += 0.04  # y_t 40 mm off its reference
    assert axis_deviation(SCENARIO, friction_laws(SCENARIO, "CM"), base, 1.5, state) == pytest.approx(0.04)


def test_a_crane_behind_its_clock_slows_the_path_down(base):
    """No force bias, the payload on the plan 0.07 s behind the clock: the lag caps the rate at
    1 - (1 - ``rho_min``) (lag - ``lag_on``) / ``lag_span``; the slower plan starts on the
    reference in effect (a ramp) and passes the re-check; a crane that has caught up lets the
    path speed up again (the axis deviation, which also caps the rate, left out here)."""
    options = RetimeOptions(deviation_on=float("inf"))
    retimer = Retimer(SCENARIO, base, options)
    plan = retimer(_on_plan(base, 1.43), 1.5)
    lag = retimer.results[-1].lag
    assert lag == pytest.approx(0.07, abs=0.011)
    cap = 1.0 - (lag - options.lag_on) / options.lag_span * (1.0 - options.rho_min)
    assert plan is not None and retimer.rho <= cap + 1e-12 and retimer.rho > cap - options.grid - 1e-12
    want = base.derivatives_at(np.array(1.5))[:, :4]
    assert np.max(np.abs(plan.derivatives_at(np.array(0.0))[:, :4] - want)) < 1e-9
    assert check_retimed(SCENARIO, plan, float(np.max(np.diff(base.t))) / options.rho_min).passed
    slow = retimer.rho
    for t in np.arange(1.6, 2.55, 0.1):  # on the reference from here on
        retimer(_on_plan(retimer.current, t - retimer.current_start), t)
    assert retimer.rho > slow


def test_a_crane_still_behind_while_a_slow_down_ramps_in_slows_at_once(base):
    """The crane 0.07 s behind its clock: a ramp to the capped rate. At the next tick, the
    ramp in progress and the crane further behind (0.12 s): the lower rate is taken at once
    (the plan is the base at that rate from the clock's point, the clock's rate constant),
    where a ramp started again would still run at nearly the old rate."""
    options = RetimeOptions(deviation_on=float("inf"))
    retimer = Retimer(SCENARIO, base, options)
    assert retimer(_on_plan(base, 1.43), 1.5) is not None
    ramp = retimer.clock
    assert ramp.duration > 0.0 and ramp.rho_to < 1.0
    tau = retimer.tau_at(1.6)
    plan = retimer(_on_plan(base, tau - 0.12), 1.6)
    assert plan is not None and retimer.rho < ramp.rho_to
    assert retimer.clock.duration == 0.0 and retimer.tau_at(1.7) - tau == pytest.approx(0.1 * retimer.rho, abs=1e-12)
    want = base.derivatives_at(np.array(tau))[:, :4] * retimer.rho ** np.arange(4)
    assert np.max(np.abs(plan.derivatives_at(np.array(0.0))[:, :4] - want)) < 1e-9
    assert check_retimed(SCENARIO, plan, float(np.max(np.diff(base.t))) / options.rho_min).passed


def test_a_stuck_axis_holds_the_path_and_then_stops_the_move(base):
    """y_t 50 mm behind its reference: the retimer first slows to ``rho_min`` at once, then
    stops the clock (a hold: the payload at rest at the path's point for ``hold_time``, then
    the rate ramped back up; the plan passes the re-check and ends at the goal), keeps the hold
    while it lasts, and once the clock has stood still for ``max_standstill`` stops the move
    for good: a plan at rest where the payload is on the path, and no plan after it."""
    options = RetimeOptions(max_standstill=1.5)
    retimer = Retimer(SCENARIO, base, options)

    def stuck(t):
        state = _on_plan(retimer.current, t - retimer.current_start)
        state[2] -= 0.05
        return state

    assert retimer(stuck(1.0), 1.0) is not None and retimer.rho == options.rho_min
    hold = retimer(stuck(1.1), 1.1)
    assert hold is not None and retimer.results[-1].reason == "hold" and retimer.holds == 1
    tau = retimer.results[-1].tau0
    still = hold.derivatives_at(np.linspace(0.0, options.hold_time, 21)[:-1])  # the snap jumps at its end
    assert np.max(np.abs(still[..., 0] - base.derivatives_at(np.array(tau))[:, 0])) < 1e-12
    assert np.max(np.abs(still[..., 1:])) < 1e-12
    assert check_retimed(SCENARIO, hold, float(np.max(np.diff(base.t))) / options.rho_min).passed
    assert np.max(np.abs(hold.derivatives_at(np.array(hold.duration))[:, 0] - SCENARIO.goal)) < 1e-6
    assert retimer(stuck(1.2), 1.2) is None and retimer.results[-1].reason == "holding"
    assert retimer.tau_at(1.2) == pytest.approx(tau, abs=1e-12)
    t, stop = 1.2, None
    while stop is None and t < 4.0:
        t = round(t + 0.1, 10)
        stop = retimer(stuck(t), t)
        if retimer.results[-1].status == "stopped":
            break
        stop = None
    assert retimer.results[-1].status == "stopped" and retimer.standstill >= options.max_standstill
    end = stop.derivatives_at(np.linspace(0.0, stop.duration, 11))
    assert np.max(np.abs(end[..., 1:])) < 1e-12
    here = base.derivatives_at(np.array(retimer.results[-1].tau0))[:, 0]  # where the clock stood
    assert np.max(np.abs(end[..., 0] - here)) < 1e-12
    assert np.max(np.abs(stop.states[:, [1, 3, 5, 7, 9]])) < 1e-9  # the crane's reference at rest
    assert retimer(stuck(t + 0.1), t + 0.1) is None and retimer.results[-1].status == "ended"


def _rail_ending_at_the_trolley(scenario, plan):
    """``scenario`` with its trolley's x travel ending where ``plan``'s trolley goes furthest
    (the plan rides that end while its payload swings out beyond it)."""
    import dataclasses

    top = float(np.max(plan.states[:, 0]))
    return dataclasses.replace(scenario, limits=dataclasses.replace(scenario.limits,
                                                                    trolley_x=(scenario.limits.trolley_x[0], top)))


@pytest.mark.slow
def test_a_slow_down_returns_to_full_speed_before_the_end_of_the_travel(planned):
    """three_obstacles on a rail that ends where its plan's trolley goes furthest, braking into
    the goal while the payload swings out past that end: every slower run of the rest needs
    travel the rail does not have, so without a return (``return_ramps=()``) no slow-down
    passes the re-check. With it, a bias slows the plan down: the retimed plan passes the
    re-check, its trolley stays on the rail on dense samples, up to its return it is the base
    plan at the slower rate, and after it the base plan at full speed (the clock back at
    rate 1)."""
    base = planned("three_obstacles", "CM")
    scenario = _rail_ending_at_the_trolley(load_scenario("three_obstacles"), base)
    longest = float(np.max(np.diff(base.t))) / RetimeOptions().rho_min
    assert check_retimed(scenario, base, longest).passed
    laws = friction_laws(scenario, "CM")
    bias = np.array([1.5, 0.0, 0.0])

    def run(options):
        retimer = Retimer(scenario, base, options)
        for t in np.arange(0.1, 1.05, 0.1):
            retimer.set_force_bias(bias, t - 0.1)
            state = flat_map(scenario.crane, laws, retimer.current.derivatives_at(np.array(t - retimer.current_start)),
                             smooth=False).state
            plan = retimer(state, t)
            if plan is not None:
                return retimer, plan, t
        return retimer, None, None

    stuck, plan, _ = run(RetimeOptions(return_ramps=()))
    assert plan is None and stuck.failures == stuck.count
    assert all("trolley_x" in r.reason for r in stuck.results)
    retimer, plan, t = run(RetimeOptions())
    assert plan is not None and retimer.rho < 1.0 and retimer.later is not None
    assert check_retimed(scenario, plan, longest).passed
    _, _, d = dense_samples(plan.t, plan.flat, plan.snap, 10)
    x_t = flat_map(scenario.crane, laws, d, smooth=False).state[..., 0]
    assert np.max(x_t) <= scenario.limits.trolley_x[1] + 1e-3 * max(map(abs, scenario.limits.trolley_x))  # re-check's
    tau, up = retimer.results[-1].tau0, retimer.later
    assert up.rho_from == retimer.rho and up.rho_to == 1.0 and up.tau > tau
    here = plan.derivatives_at(np.array(up.start - t))[:, :2]  # where the return starts: the base at the slow rate
    want = base.derivatives_at(np.array(up.tau))[:, :2] * np.array([1.0, retimer.rho])
    assert np.max(np.abs(here - want)) < 1e-9
    back = up.start + up.duration - t  # the return's end, on the plan's clock
    u = np.linspace(back, plan.duration, 201)
    assert np.max(np.abs(plan.derivatives_at(u)[..., :4] - base.derivatives_at(u - plan.duration + base.duration)[
        ..., :4])) < 1e-9
    after = up.start + up.duration + 0.5
    assert retimer.tau_at(after + 0.1) - retimer.tau_at(after) == pytest.approx(0.1, abs=1e-12)
    assert plan.duration > base.duration - tau


def test_retime_options_are_checked():
    with pytest.raises(ValueError, match="rho_min"):
        RetimeOptions(rho_min=0.0)
    with pytest.raises(ValueError, match="evaluate"):
        RetimeOptions(evaluate="psychic")
    with pytest.raises(ValueError, match="return_ramps"):
        RetimeOptions(return_ramps=(0.0,))


def test_retime_and_replan_together_exit_2(tmp_path, capsys):
    from crane_test_data import make_plan

    from drake_crane.cli import main
    from drake_crane.files import save_plan

    path, out = tmp_path / "plan.npz", tmp_path / "s.npz"
    save_plan(path, make_plan(SCENARIO, duration=5.004, dt=0.012, model="CM", lift=0.3))
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--retime", "10", "--replan", "10"]) == 2
    assert "--retime" in capsys.readouterr().err and not out.exists()
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--retime", "0"]) == 2
    assert "--retime" in capsys.readouterr().err and not out.exists()


@pytest.mark.slow
def test_a_retimed_closed_loop_run_stays_in_the_limits_and_ends_at_the_goal(base, tmp_path, capsys):
    """``simulate --retime 10`` on hoist_over with the dry friction off by up to 60 %: every plan
    that took effect has its feedforward within the force limits, the run ends at rest at the
    goal, and the retiming slowed the move down (its plan ends after the base plan's)."""
    import json

    from drake_crane.cli import main
    from drake_crane.files import load_simulation, save_plan

    path, out, metrics = tmp_path / "plan.npz", tmp_path / "sim.npz", tmp_path / "m.json"
    save_plan(path, base)
    assert main(["simulate", "hoist_over", str(path), "-o", str(out), "--retime", "10", "--friction-variation",
                 "0.6", "--seed", "30", "--json", str(metrics)]) == 0
    assert "retiming        10 Hz:" in capsys.readouterr().out
    m = json.loads(metrics.read_text())
    sim = load_simulation(out)
    lower, upper = SCENARIO.limits.force_bounds()
    ff = sim.extras["u_ff"]
    tol = 1e-3 * np.maximum(np.abs(lower), np.abs(upper)) + 1e-9
    assert np.all(ff <= upper + tol) and np.all(ff >= lower - tol)
    assert m["replan"]["switches"] >= 1 and m["plan_duration"] > base.duration
    retime = m["retime"]
    assert retime["calls"] == m["replan"]["count"] and retime["retimes"] == m["replan"]["switches"]
    assert retime["slowest_rate"] < 1.0 and retime["stopped_at"] is None
    assert sim.metrics["retime"] == retime  # the simulation file carries it too
    assert m["rest"]["state"] == "at rest" and m["final"]["goal_error"] < 2e-3


@pytest.mark.slow
def test_a_pushed_retimed_run_slows_at_once_for_a_crane_still_behind_and_keeps_clear(planned):
    """three_obstacles, the CM plan, a push of 0.1 m/s on the payload in -x at mid-move, where
    x rides its force limit: the trolley falls behind its reference and the retimer slows
    the path. A slow-down for a crane still behind its clock (lag or deviation above its
    threshold) while the slow-down ramp of the tick before is in progress takes effect at the
    next tick (the clock then advances by the new rate times the period), and the payload,
    whose other axes wait for x, keeps at least half the plan's safety margin from every
    obstacle; with the default damping it ends with less than half the residual swing of
    the plan run alone under the same push."""
    from drake_crane.simulation import simulate_plan
    from drake_crane.simulation.disturbances import Push

    scenario = load_scenario("three_obstacles")
    plan = planned("three_obstacles", "CM")
    pushes = [Push(plan.duration / 2, (-0.1, 0.0, 0.0))]
    retimer = Retimer(scenario, plan)
    retimed = simulate_plan(scenario, plan, pushes=pushes, replan=retimer, replan_hz=10.0)
    alone = simulate_plan(scenario, plan, pushes=pushes)
    opt = retimer.options

    def rate(a, b) -> float:  # the clock's mean rate from call a to call b
        return (b.tau0 - a.tau0) / (b.t - a.t)

    def behind(r) -> bool:
        return r.status == "retimed" and r.reason == "" and (r.lag > opt.lag_on or r.deviation > opt.deviation_on)

    r = retimer.results
    again = [(a, b, c) for before, a, b, c in zip(r, r[1:], r[2:], r[3:])
             if behind(a) and behind(b) and a.rho < rate(before, a) - 1e-9  # a slows down,
             and rate(a, b) > a.rho + 1e-9 and b.rho < a.rho]  # by a ramp still running at b, and b slows further
    assert again, "the push should leave the crane behind its clock at consecutive ticks"
    for a, b, c in again:
        assert rate(b, c) == pytest.approx(b.rho, abs=1e-9)
    col = retimed.metrics["collisions"]
    assert not col["any"]
    assert min(col["payload"]["min_clearance"], col["rope"]["min_clearance"]) >= 0.5 * scenario.planner.safety_margin
    assert retimed.metrics["residual_oscillation"] < 0.5 * alone.metrics["residual_oscillation"]
