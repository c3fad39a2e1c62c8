"""``python -m drake_crane.planning.warm``: compile the planner's numba kernels into numba's
on-disk cache now (the README's install step), so that the first plan after an install is
not slower than the next ones (:func:`.compiled.compile_ahead`, the path evaluator and
RRT*'s check; :func:`.path_hessian.compile_ahead`, the exact Hessian of the fine stages)."""

from __future__ import annotations

from . import compiled, path_hessian


def compile_ahead() -> float:
    """Both steps; the seconds they took [s]."""
    return compiled.compile_ahead() + path_hessian.compile_ahead()


if __name__ == "__main__":
    print(f"drake-crane: planning kernels compiled in {compile_ahead():.1f} s (numba's on-disk cache)")
