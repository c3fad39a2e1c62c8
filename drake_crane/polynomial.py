"""The one polynomial evaluator: the dry-friction magnitudes C(p) of FORMAT.md are
polynomials in the axis position, evaluated by the scenario checks, the friction laws, the
simulator, the identification and the figures with :func:`polynomial`."""

from __future__ import annotations


def polynomial(coefficients, position):
    """c0 + c1 p + ... + c4 p^4, for any scalar type (Horner)."""
    result = 0.0 * position + coefficients[-1]
    for c in reversed(coefficients[:-1]):
        result = result * position + c
    return result
