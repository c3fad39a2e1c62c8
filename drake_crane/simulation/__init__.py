"""The closed-loop simulator (the paper's Crane3DSim): true stick-slip friction, PI with
anti-windup, plan feedforward, metrics.

Python API::

    from drake_crane.simulation import simulate_plan
    sim = simulate_plan(scenario, plan, gains=None, options=SimulationOptions(friction_variation=0.3, seed=1))
    sim = simulate_plan(scenario, plan, friction_variation=0.3, seed=1)  # the same, shorter
    sim.metrics["max_tracking_error"]

Modules: ``friction_law`` (the friction law and its block), ``stick_slip`` (stick-slip plant), ``controller`` (PI +
anti-windup, gains), ``feedforward`` (plan -> reference and u_ff), ``uncertainty``
(seeded friction perturbation), ``disturbances`` (pushes on the payload), ``replanning``
(replanning in the loop), ``closed_loop`` (the one DiagramBuilder function), ``runner``
(advancing it knot by knot), ``options`` (:class:`SimulationOptions`), ``results`` (``simulate_plan``), ``metrics``, ``diagram`` (Graphviz). The ``simulate`` command is
:mod:`drake_crane.commands.simulate`.
"""

from .closed_loop import ClosedLoop, build_closed_loop
from .options import (ACCURACY, MAX_STEP, SAMPLE_PERIOD, SETTLE, WITNESS_ISOLATION, SimulationOptions,
                      load_simulation_options)
from .results import simulate_plan
from .runner import run_closed_loop
from .controller import AxisGains, PIController, PIGains
from .disturbances import GoalMove, Push
from .feedforward import FeedforwardSource
from .metrics import RunSignals, compute_metrics
from .friction_law import FrictionLawSystem, SimFrictionLaws
from .stick_slip import StickSlipCranePlant
from .uncertainty import simulator_friction

__all__ = ["ACCURACY", "MAX_STEP", "SAMPLE_PERIOD", "SETTLE", "WITNESS_ISOLATION", "AxisGains", "ClosedLoop",
           "FeedforwardSource", "FrictionLawSystem", "GoalMove", "PIController", "PIGains", "Push", "SimFrictionLaws",
           "SimulationOptions",
           "RunSignals", "StickSlipCranePlant", "build_closed_loop", "compute_metrics", "run_closed_loop",
           "load_simulation_options", "simulate_plan", "simulator_friction"]
