"""IPOPT for the trajectory NLP: its options (each measured on the shared scenarios), the
filter of Drake's iteration-limit warning, and what the planner reads from IPOPT's log
(iterations, final constraint violation)."""

from __future__ import annotations

import logging
import re

# IPOPT options, each measured on the shared scenarios (hoist_over / three_obstacles, CM):
IPOPT_OPTIONS: dict[str, object] = {
    "hessian_approximation": "limited-memory",  # Drake passes no Hessian
    # Each L-BFGS pair costs two extra back-solves per iteration; 3 pairs were as fast to
    # converge as 6 or 12 here (44-49 iterations) and cheapest per iteration. (Stages that
    # start from a previous solution use one pair: stages.WARM_START_OPTIONS.)
    "limited_memory_max_history": 3,
    # IPOPT resets the L-BFGS memory after this many consecutive skipped updates (default 2):
    # with 2, hoist_over SM's first coarse stage crawled with resets (119 iterations; 56 with 5).
    "limited_memory_max_skipping": 5,
    "linear_solver": "spral",  # the only one bundled
    "spral_scaling": "none",  # SPRAL's default scaling dominates the run time (docs/PAPER_NOTES.md)
    # Small supernodes: factorization 2x faster than the default 32 (128: 10x slower).
    "spral_nemin": 4,
    # The guess is feasible and strictly interior: the adaptive mu strategy pushed it away
    # (T grew from 5.1 s to 7.7 s in 40 iterations); monotone from 1e-3 converged.
    "mu_strategy": "monotone",
    "mu_init": 1e-3,
    # Decrease mu once the barrier problem is solved to 1000 mu (default 10 mu): with 10,
    # warm-started fine solves crawled at mu = 1e-5 with the dual infeasibility stuck just
    # above 10 mu (three_obstacles SM: 545 iterations; hoist_over SM: 1349). Fine-stage
    # iterations, same starts: hoist_over SM 1349 / 480 / 111 / 93 for 10 / 30 / 100 / 1000;
    # three_obstacles SM 545 / - / 58 / 51, CM 62 / - / - / 51; T equal or slightly better.
    "barrier_tol_factor": 1000,
    "tol": 1e-6,
    "constr_viol_tol": 1e-7,
    # Stop early ("acceptable") once the iterate is feasible to 1e-7, the complementarity is
    # below 1e-6 (i.e. the barrier parameter is small, so no premature stop at a large mu:
    # with 1e-3 the fine stage stopped 0.9 % above the optimum) and the objective changed by
    # less than 1e-6 (relative) for 5 iterations: the tail of the quasi-Newton method only
    # polishes the multipliers. T agrees with a tol = 1e-6 solve to 1e-5.
    "acceptable_tol": 1e-2,
    "acceptable_constr_viol_tol": 1e-7,
    "acceptable_compl_inf_tol": 1e-6,
    "acceptable_obj_change_tol": 1e-6,
    "acceptable_iter": 5,
    "max_iter": 3000,
    "print_level": 0,
}

# The same options for IPOPT with MUMPS (``solver="ipopt-mumps"``, :mod:`.ipopt_c`): SPRAL's
# dropped; MUMPS's own scaling and permutation off (fine stage of hoist_over CM from its own
# optimum: 58 iterations, 19.3 s CPU with them; 32 iterations, 3.8 s without; Drake's SPRAL
# path 28 iterations, 9.4 s).
MUMPS_OPTIONS: dict[str, object] = {
    **{k: v for k, v in IPOPT_OPTIONS.items() if not k.startswith("spral_")},
    "linear_solver": "mumps",
    "mumps_permuting_scaling": 0,
    "mumps_scaling": 0,
    # The fill-reducing ordering: approximate minimum fill (AMF, ICNTL(7) = 2) instead of
    # MUMPS's automatic choice, which takes METIS here (the same times as 5). Our KKT matrix
    # is block-banded (one interval's 16 variables and its rows, chained by the dynamics);
    # at the same iterates AMF's factorizations and back-solves take 1.5-1.75x less time
    # (docs/BENCHMARKS.md, "IPOPT with MUMPS").
    "mumps_pivot_order": 2,
    # MUMPS's working space: its own estimate plus 50 % (IPOPT's default, 1000 %, allocates
    # 11x the estimate at every factorization; glibc serves such a block by mmap, so each
    # factorization page-faults fresh memory). Same factorizations, so the same iterations
    # and T, with a few percent of the page faults (docs/BENCHMARKS.md, "MUMPS's working
    # space"). Should the estimate not do, IPOPT doubles it and factorizes again.
    "mumps_mem_percent": 50,
    "sb": "yes",  # no IPOPT banner on standard output (Drake's wrapper prints none either)
}


class _NoIterationLimitWarning(logging.Filter):
    """Drops Drake's warning that IPOPT stopped at its iteration limit (with a hint about
    unbounded variables): the planner reports every solve's status itself, and a cold stage
    stopped there may be expected (``StageTuning.cold_max_iter``)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "maximum iteration limit" not in record.getMessage()


def _constraint_violation(log_text: str) -> float | None:
    """The final (unscaled) constraint violation IPOPT reports in its log, if any."""
    m = re.search(r"Constraint violation\.*:\s*\S+\s+(\S+)", log_text)
    return float(m.group(1)) if m else None


def _read_ipopt_log(path: str) -> tuple[int, str]:
    """(iterations, log text) from an IPOPT output file."""
    try:
        text = open(path).read()
    except OSError:
        return -1, ""
    m = re.search(r"Number of Iterations\.*:\s*(\d+)", text)
    return (int(m.group(1)) if m else -1), text
