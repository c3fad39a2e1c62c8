"""3-D text labels as flat triangle meshes (WebGL has no text; Meshcat draws meshes)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pydrake.geometry import Meshcat, Rgba
from pydrake.math import RigidTransform, RotationMatrix

from .style import TEXT_COLOR, TEXT_HEIGHT


@lru_cache(maxsize=256)
def _text_bitmap(text: str) -> np.ndarray:
    """Boolean bitmap (rows top-down) of ``text`` in DejaVu Sans Bold, ~40 px capitals."""
    from matplotlib import font_manager
    from matplotlib.ft2font import FT2Font

    font = FT2Font(font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans",
                                                                      weight="bold")))
    font.set_size(40, 72)
    font.set_text(text, 0.0)
    font.draw_glyphs_to_bitmap(antialiased=False)
    image = np.asarray(font.get_image())
    return image > 127


def text_mesh(text: str, height: float = TEXT_HEIGHT, *, left: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (3, N) and faces (3, M) of flat text in the local x-y plane.

    Centred on the origin, or starting at it (``left``).

    Built from one quad per horizontal run of lit pixels; ``height`` is the bitmap
    height in metres (about the capital height).
    """
    bitmap = _text_bitmap(text)
    rows, cols = bitmap.shape
    if rows == 0 or not bitmap.any():
        return np.zeros((3, 0)), np.zeros((3, 0), dtype=np.int32)
    pixel = height / rows
    vertices, faces = [], []
    for r in range(rows):
        line = np.concatenate([[False], bitmap[r], [False]]).astype(np.int8)
        starts = np.flatnonzero(np.diff(line) == 1)
        ends = np.flatnonzero(np.diff(line) == -1)
        y0, y1 = (rows - r - 1) * pixel, (rows - r) * pixel
        for c0, c1 in zip(starts, ends):
            x0, x1 = c0 * pixel, c1 * pixel
            k = len(vertices)
            vertices += [(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0)]
            faces += [(k, k + 1, k + 2), (k, k + 2, k + 3)]
    v = np.array(vertices, dtype=float).T
    v[0] -= 0.0 if left else cols * pixel / 2
    v[1] -= rows * pixel / 2
    return np.asfortranarray(v), np.asfortranarray(np.array(faces, dtype=np.int32).T)


def add_label(meshcat: Meshcat, path: str, text: str, position, rotation: RotationMatrix,
              color: Rgba = TEXT_COLOR, height: float = TEXT_HEIGHT, *, left: bool = False) -> None:
    """3-D text at ``position`` [m] (its centre, or its left end if ``left``), in the plane
    given by ``rotation``."""
    vertices, faces = text_mesh(text, height, left=left)
    if faces.shape[1] == 0:
        return
    meshcat.SetTriangleMesh(path, vertices, faces, color)
    meshcat.SetTransform(path, RigidTransform(rotation, np.asarray(position, dtype=float)))
