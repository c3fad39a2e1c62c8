"""The options of a replan (:class:`ReplanOptions`): how the rest of a move is solved from a
measured crane state and what it may cost (:mod:`.replanner`)."""

from __future__ import annotations

from dataclasses import dataclass, field

CONTINUITY = ("state", "tension", "force")  # ReplanOptions.continuity


@dataclass
class ReplanOptions:
    """How a replan is solved and what it may cost.

    Attributes:
        spacing: knot spacing of a replan's mesh [s] (the remaining duration over
            round(remaining / spacing) intervals, at least ``min_intervals``); with a
            ``period`` the largest spacing up to it that divides the period.
        period: the time between replans [s], if known (None: the time since the last
            replan, once there is one). Knots that divide it make the next replan's mesh
            continue this one's, so that its guess, this solution's rest, is feasible on it.
        min_intervals: fewest knot intervals of a replan.
        min_duration: shortest reference duration of a replan [s] (near or after the plan's
            end the rest of the move is stretched to it: a disturbed crane may need longer).
        end_window: the end-of-move rule: within this time of the current plan's end [s] (or
            after it), a state within ``end_tolerance`` of the plan keeps the plan (status
            ``"settled"``): the rest of the move is short, the PI tracks it to rest at the goal,
            and a replan there has little to gain and little time to converge.
        end_tolerance: how far a state may differ from the plan's there (each of the 10
            values, SI: m, m/s, rad, rad/s) and still keep the plan.
        blend: duration [s] over which the guess's start is blended from the measured state
            into the current plan (at most half the remaining duration).
        max_iter: IPOPT's iteration limit per replan.
        budget: the whole replan's CPU-time budget [s] (setup, solve and re-check); IPOPT
            gets what the setup leaves of it (its ``max_cpu_time``), and a replan over it keeps
            the current plan and counts as a miss.
        exact_hessian: IPOPT's Newton method on the exact Hessian (else L-BFGS).
        screen: keep only the path rows near active along the guess (as the fine stages).
        dual_start: start the duals from the previous replan's (shifted in time).
        force_sigmas: where in each knot interval the force rows of a replan are sampled
            (fractions of the spacing; None: the plan's), e.g. more points where a replan's
            coarser mesh lets the force exceed its limit between the samples.
        obstacle_sigmas: the same for the clearance rows (None: the plan's).
        force_backoff: the force limits of a replan tightened by this much more than the
            plan's [N] (a margin for the force between the samples).
        clearance_extra: the clearance rows of a replan require this much more than the
            plan's [m] (a margin for the clearance between the samples; the re-check checks
            the safety margin; from a start closer than the rows' margin, ramped in as
            ``margin_ramp`` says).
        margin_ramp: a replan from a state within the rows' margin M (``planner.safety_margin``
            plus ``clearance_extra``) of an obstacle (outside it), with clearance c0 from it
            (or heading into the margin: c0 the clearance the pre-check's stopping bound says
            it comes to whatever the forces do, ``precheck.stopping_reach``),
            requires min(M, c0 - ``margin_slack``) (at least c0 / 2) from that obstacle at its
            start, rising linearly to M over its first ``margin_ramp`` seconds (per knot
            interval, at the interval's start), and its re-check checks that ramped margin (at
            most the safety margin): a crane inside the margin needs a plan that takes it back
            out. 0: no replan from within the safety margin (the pre-check refuses the state,
            as ``plan --from-state``).
        margin_slack: how much closer than its start [m] a replan from within the margin may
            take the rope at first (a crane moving towards the obstacle cannot turn at once).
        headroom: force headroom left to the PI by a replan [N]: its force limits tightened
            by ``headroom`` times min(1, t / ``headroom_ramp``) at its time t [s], none at its
            start (a crane on a time-optimal plan is at a force limit there) and all of it
            from ``headroom_ramp`` on, so that the PI keeps the authority to pull the crane
            onto the new plan.
        learn_friction: plan and re-check with the dry friction the crane shows: in the closed
            loop the simulator estimates a scale of each axis's dry friction from the run
            (``simulation/friction_estimate.py``) and hands it over before each replan
            (:meth:`~.replanner.Replanner.set_friction_scale`); off, every replan plans with the scenario's.
        friction_step: with ``learn_friction``, a new estimate replaces the scales planned with
            only once some axis's differs from them by more than this (a changed friction
            moves the optimum away from the warm start, so the scales change in steps).
        friction_max_iter: with ``learn_friction``, the iteration limit of the replans after
            the scales changed, until one succeeds (their warm start was planned with the old
            friction; at most ``max_iter``: ``max_iter``).
        continuity: what a replan's start takes over beyond the crane state: ``"state"`` only
            the state (the rope tension at the switch is the replan's to choose, so the
            feedforward force may jump there); ``"tension"`` also the rope tension per payload
            mass and its rate of the plan in effect at the instant the new plan takes over;
            ``"force"`` also that plan's snap there, which with the tension decides the trolley
            accelerations: on the plan, the feedforward force then continues without a jump.
            A replan that cannot meet the pins within the force limits fails and keeps the plan.
        guess_on_dynamics: move the guess onto the NLP's exact dynamics first
            (``start_guess.on_the_dynamics``): the plan's rest resampled on the replan's
            knots meets them only where its own knots fall on the new ones.
        force_bias: leave the PI the force it adds: in the closed loop the simulator hands the
            PI's integrator force over before each replan (:meth:`~.replanner.Replanner.set_force_bias`), and
            the replan plans and re-checks with each axis's force limits shifted by it, so that
            the planned force plus the PI's stays within the limits (:func:`~.force_bias.shifted_limits`); off,
            every replan plans with the whole limits.
        bias_keep: with ``force_bias``, the fraction (0..1) of the room between the force that
            holds the crane at rest at the goal and each limit that the shifted limits keep
            (the bias is clipped to leave it).
        bias_step: with ``force_bias``, a new bias replaces the one planned with only once some
            axis's differs from it by more than this [N] (a changed bias moves the optimum away
            from the warm start, so the bias changes in steps).
        bias_max_iter: with ``force_bias``, the iteration limit of the replans after the bias
            changed, until one succeeds (at least ``max_iter``).
    """

    spacing: float = 0.04
    twin: bool = True
    period: float | None = None
    min_intervals: int = 8
    min_duration: float = 0.25
    end_window: float = 0.5
    end_tolerance: float = 0.05
    blend: float = 0.4
    max_iter: int = 40
    budget: float = 0.25
    exact_hessian: bool = True
    convex_hessian: bool = False
    screen: bool = True
    dual_start: bool = True
    force_sigmas: tuple[float, ...] | None = None
    obstacle_sigmas: tuple[float, ...] | None = None
    force_backoff: float = 0.0
    clearance_extra: float = 0.0
    margin_ramp: float = 0.3
    margin_slack: float = 0.002
    headroom: float = 0.0
    headroom_ramp: float = 0.3
    learn_friction: bool = False
    friction_step: float = 0.1
    friction_max_iter: int = 200
    continuity: str = "state"
    guess_on_dynamics: bool = False
    force_bias: bool = False
    bias_keep: float = 0.5
    bias_step: float = 0.5
    bias_max_iter: int = 200
    ipopt_options: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.continuity not in CONTINUITY:
            raise ValueError(f"continuity must be one of {', '.join(CONTINUITY)}, got {self.continuity!r}")
