"""Read back what a Meshcat ``StaticHtml()`` page contains (test helper).

The page embeds every Meshcat command as a base64 msgpack message
(``fetch("data:application/octet-binary;base64,...")``). This is a minimal msgpack
decoder (the subset Meshcat writes) so tests can inspect objects, transforms and the
animation without extra dependencies.
"""

from __future__ import annotations

import base64
import re
import struct
from pathlib import Path

import numpy as np

_EXT_DTYPES = {0x12: np.uint8, 0x13: np.uint16, 0x14: np.uint32, 0x15: np.uint32, 0x16: np.uint32,
               0x17: np.float32, 0x18: np.float64, 0x11: np.int8}


class _Reader:
    def __init__(self, data: bytes):
        self.data = data
        self.pos = 0

    def take(self, n: int) -> bytes:
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt: str):
        size = struct.calcsize(fmt)
        return struct.unpack(fmt, self.take(size))[0]

    def read(self):
        b = self.take(1)[0]
        if b <= 0x7F:
            return b
        if b >= 0xE0:
            return b - 0x100
        if 0x80 <= b <= 0x8F:
            return self._map(b & 0x0F)
        if 0x90 <= b <= 0x9F:
            return [self.read() for _ in range(b & 0x0F)]
        if 0xA0 <= b <= 0xBF:
            return self.take(b & 0x1F).decode()
        simple = {0xC0: None, 0xC2: False, 0xC3: True}
        if b in simple:
            return simple[b]
        formats = {0xCA: ">f", 0xCB: ">d", 0xCC: ">B", 0xCD: ">H", 0xCE: ">I", 0xCF: ">Q",
                   0xD0: ">b", 0xD1: ">h", 0xD2: ">i", 0xD3: ">q"}
        if b in formats:
            return self.unpack(formats[b])
        if b in (0xD9, 0xDA, 0xDB):
            n = self.unpack({0xD9: ">B", 0xDA: ">H", 0xDB: ">I"}[b])
            return self.take(n).decode()
        if b in (0xC4, 0xC5, 0xC6):
            n = self.unpack({0xC4: ">B", 0xC5: ">H", 0xC6: ">I"}[b])
            return self.take(n)
        if b in (0xDC, 0xDD):
            n = self.unpack(">H" if b == 0xDC else ">I")
            return [self.read() for _ in range(n)]
        if b in (0xDE, 0xDF):
            return self._map(self.unpack(">H" if b == 0xDE else ">I"))
        fixext = {0xD4: 1, 0xD5: 2, 0xD6: 4, 0xD7: 8, 0xD8: 16}
        if b in fixext:
            return self._ext(fixext[b])
        if b in (0xC7, 0xC8, 0xC9):
            return self._ext(self.unpack({0xC7: ">B", 0xC8: ">H", 0xC9: ">I"}[b]))
        raise ValueError(f"unsupported msgpack byte 0x{b:02x} at {self.pos - 1}")

    def _map(self, n: int) -> dict:
        out = {}
        for _ in range(n):
            key = self.read()
            out[key] = self.read()
        return out

    def _ext(self, n: int):
        kind = self.unpack(">b")
        payload = self.take(n)
        dtype = _EXT_DTYPES.get(kind)
        return np.frombuffer(payload, dtype=dtype) if dtype else (kind, payload)


def decode(data: bytes):
    """One msgpack value from bytes."""
    return _Reader(data).read()


def messages(html: str | Path) -> list[dict]:
    """All Meshcat commands embedded in a StaticHtml page, in order."""
    text = Path(html).read_text() if isinstance(html, Path) else html
    blobs = re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', text)
    return [decode(base64.b64decode(b)) for b in blobs]


def object_paths(msgs: list[dict]) -> set[str]:
    """Paths that received a ``set_object`` command."""
    return {m["path"] for m in msgs if m.get("type") == "set_object"}


def animation(msgs: list[dict]) -> list[dict]:
    """The animations (one per path) of the last ``set_animation`` command."""
    anims = [m for m in msgs if m.get("type") == "set_animation"]
    return anims[-1]["animations"] if anims else []


def animation_duration(msgs: list[dict]) -> float:
    """Length of the animation [s]: last keyframe / frame rate."""
    longest = 0.0
    for a in animation(msgs):
        fps = a["clip"]["fps"]
        for track in a["clip"]["tracks"]:
            longest = max(longest, max(k["time"] for k in track["keys"]) / fps)
    return longest


def track(msgs: list[dict], path: str, name: str) -> tuple[np.ndarray, list]:
    """(times [s], values) of one animation track, e.g. ``('/plan/crane/payload', '.position')``."""
    for a in animation(msgs):
        if a["path"] == path:
            for t in a["clip"]["tracks"]:
                if t["name"] == name:
                    fps = a["clip"]["fps"]
                    return (np.array([k["time"] / fps for k in t["keys"]]), [k["value"] for k in t["keys"]])
    raise KeyError(f"no track {name} at {path}")
