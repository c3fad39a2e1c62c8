"""The closed-loop simulator (the paper's Crane3DSim): true stick-slip friction, PI with
anti-windup, plan feedforward, metrics.

Python API::

    from drake_crane.simulation import simulate_plan
    sim = simulate_plan(scenario, plan, gains=None, friction_variation=0.0, seed=0)
    sim.metrics["max_tracking_error"]

Modules: ``friction_law`` (the friction law and its block), ``stick_slip`` (stick-slip plant), ``controller`` (PI +
anti-windup, gains), ``feedforward`` (plan -> reference and u_ff), ``uncertainty``
(seeded friction perturbation), ``closed_loop`` (the one DiagramBuilder function), ``runner``
(advancing it knot by knot), ``results`` (``simulate_plan``), ``metrics``, ``diagram`` (Graphviz). The ``simulate`` command is
:mod:`drake_crane.commands.simulate`.
"""

from .closed_loop import ACCURACY, MAX_STEP, SAMPLE_PERIOD, SETTLE, WITNESS_ISOLATION, ClosedLoop, build_closed_loop
from .results import simulate_plan
from .runner import run_closed_loop
from .controller import AxisGains, PIController, PIGains
from .feedforward import FeedforwardSource
from .metrics import compute_metrics
from .friction_law import FrictionLawSystem, SimFrictionLaws
from .stick_slip import StickSlipCranePlant
from .uncertainty import simulator_friction

__all__ = ["ACCURACY", "MAX_STEP", "SAMPLE_PERIOD", "SETTLE", "WITNESS_ISOLATION", "AxisGains", "ClosedLoop",
           "FeedforwardSource", "FrictionLawSystem", "PIController", "PIGains", "SimFrictionLaws",
           "StickSlipCranePlant", "build_closed_loop", "compute_metrics", "run_closed_loop",
           "simulate_plan", "simulator_friction"]
