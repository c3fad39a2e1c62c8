"""The compiled (numba) signatures every shape's kernels share, so that one compiled
planner kernel serves every shape: the planner passes each kind's functions as first-class
functions in typed lists (one entry per registered shape), indexed by the obstacle's kind.

Arguments: ``prm`` (P,) the shape's parameters (``module.params``); points and normals (3,)
[m]. Units: metres.
"""

from __future__ import annotations

from numba import types

_V = types.float64[::1]
_F = types.float64

#: ``point(p, prm, n) -> d``: distance [m] from the point p to the shape (0 inside); n
#: receives the gradient of d in p (the outward unit normal; 0 inside).
POINT = _F(_V, _V, _V)
#: ``segment(a, b, prm) -> (d, s)``: exact distance [m] from the segment a->b to the shape and
#: the closest segment parameter s in [0, 1].
SEGMENT = types.UniTuple(_F, 2)(_V, _V, _V)
#: ``point_hessian(p, prm, n, d, H)``: H (3, 3) = d2 d / dp2 at p, d > 0 the distance and n
#: the normal from ``point``.
POINT_HESSIAN = types.void(_V, _V, _V, _F, types.float64[:, ::1])
#: ``hanging(x, y, z, prm, payload_only) -> d``: distance [m] from the payload point (x, y, z)
#: and the vertical rope above it up to z = 0 (only the point if ``payload_only``).
HANGING = _F(_F, _F, _F, _V, types.boolean)
#: ``signed(x, y, z, prm) -> d``: signed distance [m] (positive outside, minus the
#: penetration depth inside).
SIGNED = _F(_F, _F, _F, _V)

SIGNATURES = {"point": POINT, "segment": SEGMENT, "point_hessian": POINT_HESSIAN, "hanging": HANGING,
              "signed": SIGNED}
