"""IPOPT through its own C interface (``IpStdCInterface.h``), with MUMPS: the library that
the ``casadi`` wheel ships (IPOPT 3.14 built with MUMPS, METIS and OpenBLAS by the CasADi
team), called with :mod:`ctypes`, so nothing is compiled here.

Unlike Drake's ``IpoptSolver`` (SPRAL only, x-only starting point) this path takes primal
*and* dual starting points and a choice of linear solver; the planner uses it through
``TrajectoryProblem.solve(solver="ipopt-mumps")`` (see docs/PLANNING.md,
"Solving"). Only casadi's files are used, never its Python API: ``import casadi`` is not
needed.

Shapes: n variables, m constraint rows, Jacobian in triplets (0-based). Infinite bounds
are passed as +-1e20 (IPOPT's ``nlp_*_bound_inf`` default is 1e19).
"""

from __future__ import annotations

import contextlib
import ctypes as C
import glob
import importlib.util
import os
import signal
import threading
from dataclasses import dataclass
from typing import Callable

import numpy as np

INF = 1e20

# IPOPT's options that take an integer (every other number is passed as a double).
INT_OPTIONS = frozenset({
    "max_iter", "print_level", "file_print_level", "limited_memory_max_history",
    "limited_memory_max_skipping", "acceptable_iter", "max_soc", "mumps_permuting_scaling",
    "mumps_scaling", "mumps_pivot_order", "mumps_mem_percent", "watchdog_shortened_iter_trigger",
    "max_refinement_steps", "min_refinement_steps", "print_frequency_iter"})

# ApplicationReturnStatus -> (status as Drake's IpoptSolver words it, Drake's SolutionResult
# name, success), so that both paths read the same in messages and plan files.
STATUS = {
    0: ("Success", "kSolutionFound", True),
    1: ("Stop at acceptable point", "kSolutionFound", True),
    2: ("Local infeasibility", "kInfeasibleConstraints", False),
    3: ("Stop at tiny step", "kSolverSpecificError", False),
    4: ("Divergent iterates", "kUnbounded", False),
    5: ("User requested stop", "kSolverSpecificError", False),
    6: ("Feasible point found", "kSolverSpecificError", False),
    -1: ("Max iteration exceeded", "kIterationLimit", False),
    -2: ("Restoration failure", "kSolverSpecificError", False),
    -3: ("Error in step computation", "kSolverSpecificError", False),
    -4: ("CPU time exceeded", "kIterationLimit", False),
    -5: ("Wall time exceeded", "kIterationLimit", False),
    -10: ("Too few degrees of freedom", "kInvalidInput", False),
    -11: ("Invalid problem definition", "kInvalidInput", False),
    -12: ("Invalid option", "kInvalidInput", False),
    -13: ("Invalid number detected", "kSolverSpecificError", False),
    -100: ("Unrecoverable exception", "kSolverSpecificError", False),
    -101: ("Non-IPOPT exception thrown", "kSolverSpecificError", False),
    -102: ("Out of memory", "kSolverSpecificError", False),
    -199: ("Internal error", "kSolverSpecificError", False),
}

_D = C.POINTER(C.c_double)
_I = C.POINTER(C.c_int)
_EVAL_F = C.CFUNCTYPE(C.c_bool, C.c_int, _D, C.c_bool, _D, C.c_void_p)
_EVAL_GRAD_F = C.CFUNCTYPE(C.c_bool, C.c_int, _D, C.c_bool, _D, C.c_void_p)
_EVAL_G = C.CFUNCTYPE(C.c_bool, C.c_int, _D, C.c_bool, C.c_int, _D, C.c_void_p)
_EVAL_JAC_G = C.CFUNCTYPE(C.c_bool, C.c_int, _D, C.c_bool, C.c_int, C.c_int, _I, _I, _D, C.c_void_p)
_EVAL_H = C.CFUNCTYPE(C.c_bool, C.c_int, _D, C.c_bool, C.c_double, C.c_int, _D, C.c_bool, C.c_int,
                      _I, _I, _D, C.c_void_p)
_INTERMEDIATE = C.CFUNCTYPE(C.c_bool, C.c_int, C.c_int, C.c_double, C.c_double, C.c_double,
                            C.c_double, C.c_double, C.c_double, C.c_double, C.c_double, C.c_int,
                            C.c_void_p)

_LIBRARY: "C.CDLL | None" = None
_WHY_NOT: str | None = None


def library_path() -> str:
    """The ``libipopt`` shipped in the installed ``casadi`` wheel, or ``RuntimeError`` saying
    why there is none."""
    try:
        spec = importlib.util.find_spec("casadi")
    except (ImportError, ValueError):  # e.g. an import blocked with sys.modules["casadi"] = None
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("the casadi package (which ships IPOPT with MUMPS) is not installed")
    for folder in spec.submodule_search_locations:
        found = sorted(glob.glob(os.path.join(folder, "libipopt.so*")))
        if found:
            return found[0]
    raise RuntimeError(f"no libipopt.so in the casadi package at {list(spec.submodule_search_locations)}")


def _library() -> C.CDLL:
    global _LIBRARY, _WHY_NOT
    if _LIBRARY is not None:
        return _LIBRARY
    if _WHY_NOT is not None:
        raise RuntimeError(_WHY_NOT)
    try:
        path = library_path()
        lib = C.CDLL(path)
        lib.CreateIpoptProblem.restype = C.c_void_p
        lib.CreateIpoptProblem.argtypes = [C.c_int, _D, _D, C.c_int, _D, _D, C.c_int, C.c_int, C.c_int,
                                           _EVAL_F, _EVAL_G, _EVAL_GRAD_F, _EVAL_JAC_G, _EVAL_H]
        lib.FreeIpoptProblem.argtypes = [C.c_void_p]
        lib.AddIpoptStrOption.argtypes = [C.c_void_p, C.c_char_p, C.c_char_p]
        lib.AddIpoptNumOption.argtypes = [C.c_void_p, C.c_char_p, C.c_double]
        lib.AddIpoptIntOption.argtypes = [C.c_void_p, C.c_char_p, C.c_int]
        for f in (lib.AddIpoptStrOption, lib.AddIpoptNumOption, lib.AddIpoptIntOption):
            f.restype = C.c_bool
        lib.SetIntermediateCallback.argtypes = [C.c_void_p, _INTERMEDIATE]
        lib.SetIntermediateCallback.restype = C.c_bool
        lib.IpoptSolve.argtypes = [C.c_void_p, _D, _D, _D, _D, _D, _D, C.c_void_p]
        lib.IpoptSolve.restype = C.c_int
    except (OSError, AttributeError, RuntimeError) as exc:
        _WHY_NOT = f"IPOPT with MUMPS is not available: {exc}"
        raise RuntimeError(_WHY_NOT) from exc
    _one_blas_thread(os.path.dirname(path))
    _LIBRARY = lib
    return lib


def _one_blas_thread(folder: str) -> None:
    """Run the OpenBLAS that MUMPS calls (casadi's own copy) on one thread. With its default
    of one thread per core, its threads mostly wait on this problem's small fronts: the
    three_obstacles CM plan for 0.35-0.65 kg took 160 s of CPU for about 100 s of wall time
    with 2 threads and 101 s of CPU for the same wall time with 1 (same iterations and T);
    and a study's Dask workers already use every core."""
    # The wheel holds several copies (.so, .so.0, ...); only the one MUMPS was linked
    # against is loaded, and RTLD_NOLOAD finds just that one.
    for path in sorted(glob.glob(os.path.join(folder, "libcasadi-tp-openblas.so*"))):
        try:
            C.CDLL(os.path.basename(path), mode=os.RTLD_NOLOAD | os.RTLD_LAZY).openblas_set_num_threads(1)
        except (OSError, AttributeError):
            continue


def available() -> tuple[bool, str]:
    """(whether this path can run, why not)."""
    try:
        _library()
    except RuntimeError as exc:
        return False, str(exc)
    return True, ""


@dataclass
class NLP:
    """An NLP in IPOPT's form: min f(x) s.t. x_L <= x <= x_U, g_L <= g(x) <= g_U.

    ``jac_rows``/``jac_cols`` give the Jacobian's triplet structure and ``jacobian(x)`` its
    values in that order. ``hessian(x, obj_factor, lambda)`` (optional) gives the values of
    the Hessian of the Lagrangian obj_factor f + lambda^T g at ``hess_rows``/``hess_cols``
    (lower triangle); without it (or with ``hessian_approximation = limited-memory``) IPOPT
    uses its limited-memory quasi-Newton method.
    """

    x_lower: np.ndarray
    x_upper: np.ndarray
    g_lower: np.ndarray
    g_upper: np.ndarray
    jac_rows: np.ndarray
    jac_cols: np.ndarray
    objective: Callable[[np.ndarray], float]
    gradient: Callable[[np.ndarray], np.ndarray]
    constraints: Callable[[np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray], np.ndarray]
    hess_rows: np.ndarray | None = None
    hess_cols: np.ndarray | None = None
    hessian: Callable[[np.ndarray, float, np.ndarray], np.ndarray] | None = None


@dataclass
class Solution:
    x: np.ndarray
    status: int
    message: str
    solution_result: str  # as Drake names it, e.g. "SolutionResult.kIterationLimit"
    success: bool
    objective: float
    iterations: int
    mult_g: np.ndarray
    mult_x_lower: np.ndarray
    mult_x_upper: np.ndarray


def _finite(v: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.clip(np.asarray(v, dtype=float), -INF, INF))


class _Callbacks:
    """IPOPT's C callbacks of one solve over ``nlp``: the evaluations, the sparsity patterns
    and the iteration count. An exception raised inside a callback is kept in ``failure``
    (IPOPT is stopped by the callback's False) and raised again by :func:`solve`. The ctypes
    function objects live as long as this object, which outlives the solve."""

    def __init__(self, nlp: NLP, exact: bool, intermediate: Callable[[int, float, float], None] | None):
        self.rows = np.ascontiguousarray(nlp.jac_rows, dtype=np.intc)
        self.cols = np.ascontiguousarray(nlp.jac_cols, dtype=np.intc)
        self.h_rows = np.ascontiguousarray(nlp.hess_rows if exact else [], dtype=np.intc)
        self.h_cols = np.ascontiguousarray(nlp.hess_cols if exact else [], dtype=np.intc)
        self.failure: list[BaseException] = []
        self.iterations = 0
        self.functions = self._functions(nlp, exact, intermediate)
        self.step = self.functions[-1]

    def _functions(self, nlp: NLP, exact: bool, intermediate):
        """(eval_f, eval_g, eval_grad_f, eval_jac_g, eval_h, intermediate) as ctypes functions."""
        failure = self.failure

        def view(p, size):
            return np.ctypeslib.as_array(p, shape=(size,))

        def guarded(fn):
            def wrapped(*args):
                if failure:
                    return False
                try:
                    return fn(*args)
                except BaseException as exc:  # noqa: BLE001 - raised again after the solve
                    failure.append(exc)
                    return False
            return wrapped

        @guarded
        def eval_f(n_, x, new_x, out, _user):
            out[0] = float(nlp.objective(view(x, n_).copy()))
            return True

        @guarded
        def eval_grad_f(n_, x, new_x, out, _user):
            view(out, n_)[:] = nlp.gradient(view(x, n_).copy())
            return True

        @guarded
        def eval_g(n_, x, new_x, m_, out, _user):
            view(out, m_)[:] = nlp.constraints(view(x, n_).copy())
            return True

        @guarded
        def eval_jac_g(n_, x, new_x, m_, nele, i_row, j_col, values, _user):
            if not values:
                view(i_row, nele)[:] = self.rows
                view(j_col, nele)[:] = self.cols
            else:
                view(values, nele)[:] = nlp.jacobian(view(x, n_).copy())
            return True

        @guarded
        def eval_h(n_, x, new_x, obj_factor, m_, lam, new_lam, nele, i_row, j_col, values, _user):
            if not exact:
                return False  # limited-memory quasi-Newton: IPOPT never asks
            if not values:
                view(i_row, nele)[:] = self.h_rows
                view(j_col, nele)[:] = self.h_cols
            else:
                view(values, nele)[:] = nlp.hessian(view(x, n_).copy(), float(obj_factor), view(lam, m_).copy())
            return True

        @guarded
        def on_iteration(alg_mod, iter_count, obj, inf_pr, inf_du, mu, d_norm, reg, a_du, a_pr, ls, _user):
            self.iterations = int(iter_count)
            if intermediate is not None:
                intermediate(int(iter_count), float(obj), float(inf_pr))
            return True

        return (_EVAL_F(eval_f), _EVAL_G(eval_g), _EVAL_GRAD_F(eval_grad_f), _EVAL_JAC_G(eval_jac_g),
                _EVAL_H(eval_h), _INTERMEDIATE(on_iteration))


def _dual_start(multipliers: tuple | None, m: int, n: int):
    """(mult_g, z_L, z_U): copies of ``multipliers`` (checked against m rows, n variables), or zeros."""
    if multipliers is None:
        return np.zeros(m), np.zeros(n), np.zeros(n)
    mult_g, z_L, z_U = (np.ascontiguousarray(a, dtype=float).copy() for a in multipliers)
    if (len(mult_g), len(z_L), len(z_U)) != (m, n, n):
        raise ValueError(f"dual start of sizes {(len(mult_g), len(z_L), len(z_U))} for an NLP of "
                         f"{m} rows and {n} variables")
    return mult_g, z_L, z_U


def solve(nlp: NLP, x0: np.ndarray, options: dict, *, multipliers: tuple | None = None,
          intermediate: Callable[[int, float, float], None] | None = None) -> Solution:
    """Solve ``nlp`` from ``x0`` with IPOPT ``options``.

    ``multipliers`` (mult_g, mult_x_lower, mult_x_upper) start the duals too (set
    ``warm_start_init_point = yes`` for IPOPT to use them); ``intermediate(iteration,
    objective, primal infeasibility)`` is called after every iteration. An exception raised by
    a callback stops IPOPT and is raised again here.
    """
    lib = _library()
    n, m = len(x0), len(nlp.g_lower)
    x_L, x_U = _finite(nlp.x_lower), _finite(nlp.x_upper)
    g_L, g_U = _finite(nlp.g_lower), _finite(nlp.g_upper)
    options = {"hessian_approximation": "limited-memory", **options}
    exact = options["hessian_approximation"] == "exact"
    if exact and nlp.hessian is None:
        raise ValueError("hessian_approximation = exact needs the NLP's hessian callback")
    cb = _Callbacks(nlp, exact, intermediate)
    handle = lib.CreateIpoptProblem(n, _ptr(x_L), _ptr(x_U), m, _ptr(g_L), _ptr(g_U), len(cb.rows),
                                    len(cb.h_rows), 0, *cb.functions[:5])
    if not handle:
        raise RuntimeError("IPOPT refused the problem (CreateIpoptProblem returned NULL)")
    try:
        for key, value in options.items():
            _set_option(lib, handle, key, value)
        lib.SetIntermediateCallback(handle, cb.step)
        x = np.ascontiguousarray(x0, dtype=float).copy()
        g = np.zeros(m)
        obj = np.zeros(1)
        mult_g, z_L, z_U = _dual_start(multipliers, m, n)
        with _deferred_interrupt(cb.failure):
            status = int(lib.IpoptSolve(handle, _ptr(x), _ptr(g), _ptr(obj), _ptr(mult_g), _ptr(z_L),
                                        _ptr(z_U), None))
    finally:
        lib.FreeIpoptProblem(handle)
    if cb.failure:
        raise cb.failure[0]
    message, result, success = STATUS.get(status, (f"IPOPT status {status}", "kSolverSpecificError", False))
    return Solution(x=x, status=status, message=message, solution_result=f"SolutionResult.{result}",
                    success=success, objective=float(obj[0]), iterations=cb.iterations, mult_g=mult_g,
                    mult_x_lower=z_L, mult_x_upper=z_U)


@contextlib.contextmanager
def _deferred_interrupt(failure: list):
    """While IPOPT runs, a Ctrl-C is recorded in ``failure`` instead of raised: raised inside a
    ctypes callback, outside its ``try``, it would only be printed and IPOPT would go on. The
    next callback then stops IPOPT and :func:`solve` raises the KeyboardInterrupt. Only in
    the main thread and only over Python's own handler (a caller's handler or SIG_IGN stays)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return

    def record(signum, frame):
        if not any(isinstance(e, KeyboardInterrupt) for e in failure):
            failure.insert(0, KeyboardInterrupt())

    signal.signal(signal.SIGINT, record)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_D)


def _set_option(lib: C.CDLL, handle, key: str, value) -> None:
    name = key.encode()
    if isinstance(value, str):
        ok = lib.AddIpoptStrOption(handle, name, value.encode())
    elif isinstance(value, (bool, np.bool_)):
        ok = lib.AddIpoptStrOption(handle, name, b"yes" if value else b"no")
    elif key in INT_OPTIONS:
        ok = lib.AddIpoptIntOption(handle, name, int(value))
    else:
        ok = lib.AddIpoptNumOption(handle, name, float(value))
    if not ok:
        raise ValueError(f"IPOPT refused the option {key} = {value!r}")
