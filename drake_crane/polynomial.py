"""The one polynomial evaluator: the dry-friction magnitudes C(p) of FORMAT.md are
polynomials in the axis position, evaluated by the scenario checks, the friction laws, the
simulator, the identification and the figures with :func:`polynomial`."""

from __future__ import annotations


def polynomial(coefficients, position):
    """c0 + c1 p + ... + c4 p^4, for any scalar type (Horner). Plain arithmetic on a sequence
    of coefficients, so that numba compiles this same code (``formulas.numba_form(polynomial)``: the
    planner's path rows and the simulator's friction law)."""
    n = len(coefficients)
    result = 0.0 * position + coefficients[n - 1]
    for j in range(n - 2, -1, -1):
        result = result * position + coefficients[j]
    return result
