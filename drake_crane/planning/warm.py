"""``python -m drake_crane.planning.warm``: compile the planner's numba kernels into numba's
on-disk cache now (the README's install step), so that the first plan after an install is
not slower than the next ones (:func:`.compiled.compile_ahead`)."""

from __future__ import annotations

from .compiled import compile_ahead

if __name__ == "__main__":
    print(f"drake-crane: planning evaluator compiled in {compile_ahead():.1f} s (numba's on-disk cache)")
