"""Plan and simulation files (FORMAT.md): dataclasses, atomic writing, checked reading.

Files are written atomically (temporary file in the same folder, then ``os.replace``),
so a crash or Ctrl-C never leaves a half-written result. Extra keys beyond FORMAT.md
(e.g. ``guess_t``, ``guess_flat``, ``versions``) are kept in ``extras``.
"""

from __future__ import annotations

import functools
import io as _io
import json
import os
import platform
import uuid
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

from .errors import PlanFileError, UserInputError
from .models import MODELS

PLAN_KEYS = ("t", "flat", "snap", "states", "forces", "model", "scenario", "solve_time", "success")
SIM_KEYS = ("t", "states", "forces", "payload", "metrics")


def versions() -> dict[str, str]:
    """Software versions recorded with every result (a new dict each call)."""
    return dict(_installed_versions())


@functools.cache
def _installed_versions() -> tuple[tuple[str, str], ...]:
    # Looked up once per process: each package-metadata lookup scans the installed
    # distributions (17 ms of a 2 s plan for the six).
    out = [("python", platform.python_version())]
    for dist in ("drake-crane", "drake", "numpy", "scipy", "ompl", "matplotlib"):
        try:
            out.append((dist, metadata.version(dist)))
        except metadata.PackageNotFoundError:
            out.append((dist, "not installed"))
    return tuple(out)


def check_output_path(path: str | Path, field: str = "--output", suffixes: tuple[str, ...] = ()) -> Path:
    """Raise :class:`UserInputError` now if ``path`` cannot be written later (leaves nothing
    behind); ``field`` names the argument that gave it; ``suffixes`` (e.g. ``(".npz",)``), if
    given, are the file types the command writes."""
    path = Path(path)
    if path.is_dir():
        raise UserInputError("is a folder; give the name of the file to write", field=field,
                             source=str(path))
    if suffixes and path.suffix.lower() not in suffixes:
        raise UserInputError(f"unknown file type '{path.suffix or '(none)'}': give a name ending in "
                             f"{' or '.join(suffixes)}", field=field, source=str(path))
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UserInputError(f"cannot create the file: '{parent}' is not a folder", field=field,
                             source=str(path))
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserInputError(f"cannot create the file: folder '{parent}' is not writable",
                             field=field, source=str(path))
    probe = _sibling(parent / path.name, ".probe")
    try:  # os.access says yes to root even where no file can be made (/proc, read-only mounts)
        os.close(_create(probe))
    except OSError as e:
        raise UserInputError(f"cannot create the file in folder '{parent}': {e.strerror or e}",
                             field=field, source=str(path)) from None
    finally:
        if os.path.lexists(probe):
            os.unlink(probe)
    return path


def _sibling(path: Path, suffix: str) -> Path:
    """A new name beside ``path`` (``.<name>.<random><suffix>``). Chosen before the file
    exists, so that the code creating it removes it however it ends, also when a Ctrl-C lands
    just after the file was made."""
    return path.parent / f".{path.name}.{uuid.uuid4().hex[:16]}{suffix}"


def _create(path: Path) -> int:
    """Create ``path``, which must not exist; returns its descriptor, open for writing. Its
    mode is that of any new file (0666 less the umask)."""
    return os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)


def _write_atomic(path: str | Path, write, mode: str) -> Path:
    """Temporary file in the target folder, then ``os.replace``; nothing is left on failure."""
    path = Path(path)
    tmp = _sibling(path, ".tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with os.fdopen(_create(tmp), mode) as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise UserInputError(f"cannot write the file: {e.strerror or e}", source=str(path)) from None
        raise
    return path


def write_npz_atomic(path: str | Path, arrays: dict) -> Path:
    """Write ``arrays`` to ``path`` (.npz) atomically; returns the path."""
    return _write_atomic(path, lambda f: np.savez(f, **arrays), "wb")


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write a text file atomically."""
    return _write_atomic(path, lambda f: f.write(text), "w")


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write a binary file (e.g. a plan file's bytes) atomically."""
    return _write_atomic(path, lambda f: f.write(data), "wb")


def npz_bytes(arrays: dict) -> bytes:
    """The bytes of the .npz file holding ``arrays`` (what ``write_npz_atomic`` writes)."""
    buffer = _io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _read_npz(path: str | Path, required: tuple[str, ...], kind: str, content: bytes | None = None) -> dict:
    """The arrays of a plan or simulation file at ``path`` (or of its bytes ``content``,
    then ``path`` only names it in messages), checked for the ``required`` keys."""
    path = Path(path)
    if content is None and not path.exists():
        raise PlanFileError(f"no such {kind} file", source=str(path))
    try:
        if content is None:
            with path.open("rb") as f:
                head = f.read(4)
        else:
            head = content[:4]
    except OSError as e:
        raise PlanFileError(f"cannot read the {kind} file: {e.strerror or e}", source=str(path)) from None
    if head[:2] != b"PK":  # np.load would try a .npy or a pickle and advise allow_pickle
        raise PlanFileError(f"not a {kind} file (.npz): not a zip archive (it starts with {head!r})",
                            source=str(path))
    try:
        with np.load(path if content is None else _io.BytesIO(content), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as e:  # zipfile, pickle and format errors all mean "not a valid file"
        why = ("an array holds Python objects (pickled data), which no plan or simulation file has"
               if "allow_pickle" in str(e) else str(e))  # not numpy's advice to load it unsafely
        raise PlanFileError(f"not a readable {kind} file (.npz): {why}", source=str(path)) from None
    missing = [k for k in required if k not in arrays]
    if missing:
        other = {"plan": ("simulation", SIM_KEYS), "simulation": ("plan", PLAN_KEYS)}[kind]
        hint = ""
        if all(k in arrays for k in other[1]):
            hint = f" (it is a {other[0]} file; pass a {kind} file here)"
        raise PlanFileError(f"not a {kind} file: missing keys {missing}{hint}", source=str(path))
    for key in required:
        a = arrays[key]
        if a.dtype.kind in "biuf" and not np.all(np.isfinite(a)):
            raise PlanFileError(f"key '{key}' holds non-finite values (NaN or inf)", source=str(path))
        if a.dtype.kind in "USO" and a.shape != ():
            raise PlanFileError(f"key '{key}' must be a single text, got shape {a.shape}", source=str(path))
    if arrays["t"].ndim != 1:
        raise PlanFileError(f"key 't' must be one-dimensional, got shape {arrays['t'].shape}", source=str(path))
    return arrays


@dataclass
class Plan:
    """A planned trajectory: the payload's flat trajectory at the knots and what follows from it.

    Written by ``drake-crane plan`` and :func:`save_plan`, read by :func:`load_plan`; the keys
    and units are those of docs/FORMAT.md, "Plan". Between knots the flat state follows
    exactly from the piecewise-constant snap (:meth:`derivatives_at`).

    Attributes:
        t: (N+1,) knot times [s], from 0 to the plan's duration T.
        flat: (N+1, 12) the payload's flat state at the knots: position [m], velocity [m/s],
            acceleration [m/s^2] and jerk [m/s^3] of x, then of y, then of z.
        snap: (N, 3) the payload's snap on each interval [m/s^4].
        states: (N+1, 10) plant states ``[x_t, x_t', y_t, y_t', L, L', alpha, alpha', beta,
            beta']`` [m, m/s, rad, rad/s]; ``alpha = pi/2``, ``beta = 0`` at rest.
        forces: (N+1, 3) planned feedforward forces ``[F_x, F_y, F_l]`` [N]; ``F_l`` along
            increasing L (holding the payload: ``-m_p g``).
        model: The friction model planned with: ``"CM"``, ``"SM"`` or ``"NFM"``.
        scenario: The scenario's YAML text.
        solve_time: Wall time of the optimization [s].
        success: True only for a converged plan that passed the dense re-check.
        extras: The file's further keys (``v_eps``, ``solves``, ``recheck``, ...).
    """

    t: np.ndarray  # (N+1,) knot times [s]
    flat: np.ndarray  # (N+1, 12) flat state at the knots
    snap: np.ndarray  # (N, 3) snap per interval [m/s^4]
    states: np.ndarray  # (N+1, 10) plant states from the flat map
    forces: np.ndarray  # (N+1, 3) planned feedforward forces [N]
    model: str  # CM, SM or NFM
    scenario: str  # scenario YAML text
    solve_time: float  # [s]
    success: bool
    extras: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Final time T [s]."""
        return float(self.t[-1])

    @property
    def friction_uncertainty(self) -> float:
        """The dry-friction band P the plan is robust to (0 for a nominal plan)."""
        return float(self.extras.get("friction_uncertainty", 0.0))

    @property
    def payload_mass(self) -> tuple[float, float] | None:
        """The payload-mass range ``(lo, hi)`` [kg] the plan holds for, or None for a plan made
        for the scenario's ``mass_payload`` alone."""
        if "payload_mass" not in self.extras:
            return None
        lo, hi = (float(m) for m in np.asarray(self.extras["payload_mass"], float).reshape(2))
        return lo, hi

    def derivatives_at(self, times) -> np.ndarray:
        """Payload derivatives (..., 3, 5) at ``times`` [s] from the exact quartic pieces.

        Times are clipped to [0, T]; before 0 and after T the payload is at rest (first and
        higher derivatives zero) at its position at 0 and T.
        """
        raw = np.asarray(times, dtype=float)
        times = np.clip(raw, 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self.snap) - 1)
        out = self.piece_derivatives(k, times - self.t[k])
        out[..., 1:] = np.where(((raw < 0.0) | (raw > self.duration))[..., None, None], 0.0, out[..., 1:])
        return out

    def piece_derivatives(self, k: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Payload derivatives (..., 3, 5) of quartic piece ``k`` at local time ``tau`` [s]."""
        k = np.asarray(k)
        f = self.flat[k].reshape(k.shape + (3, 4))
        s = self.snap[k]
        tau = np.asarray(tau, dtype=float)[..., None]
        p, v, a, j = (f[..., i] for i in range(4))
        out = np.empty(k.shape + (3, 5))
        out[..., 0] = p + tau * (v + tau * (a / 2 + tau * (j / 6 + tau * s / 24)))
        out[..., 1] = v + tau * (a + tau * (j / 2 + tau * s / 6))
        out[..., 2] = a + tau * (j + tau * s / 2)
        out[..., 3] = j + tau * s
        out[..., 4] = s
        return out

    def to_arrays(self) -> dict:
        arrays = {"t": self.t, "flat": self.flat, "snap": self.snap, "states": self.states,
                  "forces": self.forces, "model": np.array(self.model),
                  "scenario": np.array(self.scenario), "solve_time": np.array(float(self.solve_time)),
                  "success": np.array(bool(self.success))}
        arrays.update(self.extras)
        return arrays


def save_plan(path: str | Path, plan: Plan) -> Path:
    """Write a plan file (``.npz``) atomically: a reader never sees a partial file.

    Args:
        path: The file to write.
        plan: The plan.

    Returns:
        The path written.
    """
    return write_npz_atomic(path, plan.to_arrays())


def load_plan(path: str | Path, content: bytes | None = None) -> Plan:
    """Read and check a plan file.

    Args:
        path: The plan file (``.npz``, docs/FORMAT.md "Plan").
        content: The file's bytes, if already read; ``path`` then only names it in messages.

    Returns:
        The plan.

    Raises:
        PlanFileError: (a :class:`~drake_crane.errors.UserInputError`) the file is unreadable,
            misses a key, or a key has the wrong shape or type; the message names the key.
    """
    a = _read_npz(path, PLAN_KEYS, "plan", content)
    n = len(a["t"]) - 1
    expected = {"t": (n + 1,), "flat": (n + 1, 12), "snap": (n, 3), "states": (n + 1, 10),
                "forces": (n + 1, 3)}
    for key, shape in expected.items():
        if a[key].shape != shape:
            raise PlanFileError(f"key '{key}' has shape {a[key].shape}, expected {shape}", source=str(path))
    if n < 1 or not np.all(np.diff(a["t"]) > 0) or a["t"][0] != 0.0:
        raise PlanFileError("key 't' must start at 0 and increase strictly", source=str(path))
    model = str(a["model"])
    if model not in MODELS:
        raise PlanFileError(f"key 'model' is '{model}', expected CM, SM or NFM", source=str(path))
    for key, kinds in (("success", "b"), ("solve_time", "iuf")):
        if a[key].shape != () or a[key].dtype.kind not in kinds:
            raise PlanFileError(f"key '{key}' must be a single {'boolean' if key == 'success' else 'number'}, "
                                f"got {a[key].dtype} of shape {a[key].shape}", source=str(path))
    extras = {k: v for k, v in a.items() if k not in PLAN_KEYS}
    return Plan(t=a["t"], flat=a["flat"], snap=a["snap"], states=a["states"], forces=a["forces"],
                model=model, scenario=str(a["scenario"]), solve_time=float(a["solve_time"]),
                success=bool(a["success"]), extras=extras)


@dataclass
class Simulation:
    """A simulated closed-loop run (docs/FORMAT.md, "Simulation").

    Attributes:
        t: (M,) sample times [s].
        states: (M, 10) simulated plant states, in the order and conventions of
            :attr:`Plan.states`.
        forces: (M, 3) applied (saturated) actuator forces ``[F_x, F_y, F_l]`` [N].
        payload: (M, 3) payload position [m].
        metrics: Collisions, rest, tracking errors [m], saturation times [s], ...
            (docs/SIMULATION.md, "Metrics").
        extras: Further arrays: reference, feedforward and feedback forces, friction, modes,
            gains, versions, ...
    """

    t: np.ndarray  # (M,) [s]
    states: np.ndarray  # (M, 10)
    forces: np.ndarray  # (M, 3) applied (saturated) forces [N]
    payload: np.ndarray  # (M, 3) [m]
    metrics: dict
    extras: dict = field(default_factory=dict)

    def to_arrays(self) -> dict:
        arrays = {"t": self.t, "states": self.states, "forces": self.forces, "payload": self.payload,
                  "metrics": np.array(json.dumps(self.metrics, sort_keys=True))}
        arrays.update(self.extras)
        return arrays


def save_simulation(path: str | Path, sim: Simulation) -> Path:
    """Write a simulation file (``.npz``) atomically.

    Args:
        path: The file to write.
        sim: The simulation.

    Returns:
        The path written.
    """
    return write_npz_atomic(path, sim.to_arrays())


def load_simulation(path: str | Path, content: bytes | None = None) -> Simulation:
    """Read and check a simulation file.

    Args:
        path: The simulation file (``.npz``, docs/FORMAT.md "Simulation").
        content: The file's bytes, if already read; ``path`` then only names it in messages.

    Returns:
        The simulation.

    Raises:
        PlanFileError: (a :class:`~drake_crane.errors.UserInputError`) the file is unreadable,
            misses a key, or a key has the wrong shape; the message names the key.
    """
    a = _read_npz(path, SIM_KEYS, "simulation", content)
    m = len(a["t"])
    for key, width in (("states", 10), ("forces", 3), ("payload", 3)):
        if a[key].shape != (m, width):
            raise PlanFileError(f"key '{key}' has shape {a[key].shape}, expected {(m, width)}",
                                source=str(path))
    try:
        metrics = json.loads(str(a["metrics"]))
    except json.JSONDecodeError as e:
        raise PlanFileError(f"key 'metrics' is not JSON: {e}", source=str(path)) from None
    extras = {k: v for k, v in a.items() if k not in SIM_KEYS}
    return Simulation(t=a["t"], states=a["states"], forces=a["forces"], payload=a["payload"],
                      metrics=metrics, extras=extras)
