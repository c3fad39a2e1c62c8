"""The obstacles the NLP's clearance rows cover: those whose bounds come within the
``tuning.obstacle_reach`` of the rope along the initial guess (the broad phase of
:mod:`drake_crane.shapes.broad`), so that a cell with many obstacles far from the way costs
rows only for the near ones. The dense re-check still covers every obstacle; if it fails on
one that was left out, the planner plans again with the obstacles near that solution too.

Units: m.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..flatness import flat_map
from ..scenario import Scenario
from ..shapes.broad import near_rope


def rope_path(scenario: Scenario, laws, derivatives: np.ndarray, v_eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Trolley and payload positions (M, 3) [m] of payload derivatives (M, 3, 5)."""
    st = flat_map(scenario.crane, laws, derivatives, smooth=True, v_eps=v_eps).state
    trolley = np.stack([st[:, 0], st[:, 2], np.zeros(len(st))], axis=-1)
    return trolley, derivatives[:, :, 0]


def near_indices(scenario: Scenario, laws, t: np.ndarray, derivatives: np.ndarray, reach: float,
                 v_eps: float) -> set[int]:
    """Indices of the obstacles within ``reach`` [m] of the rope at the samples ``t``."""
    trolley, payload = rope_path(scenario, laws, derivatives, v_eps)
    return set(int(k) for k in near_rope(scenario.obstacles, trolley, payload, reach))


def near_solution(scenario: Scenario, laws, traj, reach: float, v_eps: float) -> set[int]:
    """:func:`near_indices` along a solution's knots (a :class:`~.mesh.Trajectory`)."""
    d = np.zeros((len(traj.t), 3, 5))
    d[..., :4] = np.asarray(traj.flat).reshape(-1, 3, 4)
    d[:-1, :, 4] = traj.snap
    return near_indices(scenario, laws, traj.t, d, reach, v_eps)


def rows_scenario(scenario: Scenario, kept: set[int]) -> Scenario:
    """The scenario with only the obstacles ``kept`` (itself if that is all of them)."""
    if len(kept) == len(scenario.obstacles):
        return scenario
    return dataclasses.replace(scenario, obstacles=[o for k, o in enumerate(scenario.obstacles) if k in kept])


def failed_left_out(scenario: Scenario, kept: set[int], report) -> bool:
    """Whether the re-check failed on the clearance of an obstacle the rows left out."""
    names = {f"clearance[{o.name or f'obstacles[{k}]'}]" for k, o in enumerate(scenario.obstacles) if k not in kept}
    return any(c.name in names for c in report.failures)
