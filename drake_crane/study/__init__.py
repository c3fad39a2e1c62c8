"""The comparative study (paper Sec. IV), at scale: scenarios x ``--vary`` axes, on Dask.

Per scenario variant: plan CM, SM and NFM from the same seeded initial guess; tune the PI
gains by IAE on the NFM plan (``tuning.py``); simulate each plan in the nominal CM
simulator; then a robustness sweep of ``runs`` simulations per model with the simulator's
dry friction perturbed at levels spread evenly over 2 %..150 %. Run ``i`` uses seed
``seed + i`` for the perturbation, the same for the three models, so they face the same
frictions. All of it runs as Dask tasks (``engine.py``): a ``LocalCluster`` of ``--jobs``
workers, or an existing cluster (``--scheduler``).

Modules: ``axes`` (``--vary`` and the scenario variants), ``tasks`` (what a worker runs),
``engine`` (the Dask client, the progress bar), ``runner`` (the task graph, resume, writing
results as they finish), ``outputs`` (figures, CSV), ``report`` (report.md), ``claims`` (the paper's claims and
the numbers they judge), ``figures``, ``tuning`` (the PI gains by IAE), ``files`` (the
folder's file names, :func:`read_runs`, :func:`read_study`), ``worst_runs`` (the worst
sweep runs re-simulated, as panels for the viewer), ``api`` (:func:`study_scenario`, :func:`run_sweep`);
the CLI handlers are in :mod:`drake_crane.commands`.
"""

from .axes import AXES, BASE_VARIANT, Variant, make_variants, parse_vary
from .api import run_sweep, study_scenario
from .outputs import scenario_figures, write_runs_csv
from ..models import MODELS
from .files import RUNS_LOG, read_runs, read_study
from .runner import VARIATION_RANGE, ScenarioStudy, Settings, variation_levels
from .tasks import record

__all__ = ["AXES", "BASE_VARIANT", "MODELS", "RUNS_LOG", "VARIATION_RANGE", "ScenarioStudy", "Settings",
           "Variant", "make_variants", "parse_vary", "read_runs", "read_study", "record",
           "run_sweep", "scenario_figures", "study_scenario", "variation_levels",
           "write_runs_csv"]
