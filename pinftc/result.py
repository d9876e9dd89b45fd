"""Simulation results: sampled arrays, metrics, and atomic save/load (.npz + .json)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pinftc._kernels import LOG_BLOCKS
from pinftc._validation import nesting_problem
from pinftc.errors import OutputError, ResultFileError, UnknownNameError
from pinftc.fdi import detection_metrics
from pinftc.metrics import Metrics, MetricsConfig, compute_metrics
from pinftc.outcome import Criteria, Outcome, judge

__all__ = ["ARRAY_FIELDS", "MEASURED_FIELDS", "Result", "atomic_write_bytes", "atomic_write_text"]

Array = np.ndarray

ARRAY_FIELDS: tuple[str, ...] = ("t", *LOG_BLOCKS, "controller_state")
"""The Result's sampled arrays, in the order of a log row of the compiled path."""

MEASURED_FIELDS: tuple[str, ...] = ("q_measured", "v_measured")
"""The measured state (S24): optional in saved files (older ones have q, q̇ only)."""


@dataclass
class Result:
    """One run, one row per stored sample (every integration step, plus t = 0).

    Attributes:
        t: Times [s], (N,).
        q: Configurations, (N, nq).
        v: Velocities [rad/s], (N, nv).
        a: Accelerations q̈ from the plant [rad/s²], (N, nv).
        q_ref, v_ref, a_ref: Reference (joint angles), (N, nv).
        tau: Commanded torque τ [N m], (N, nv).
        tau_applied: Torque reaching the joints, after saturation and fault (S2), (N, nv).
        saturated: Whether each joint's command was clipped, (N, nv).
        e1: Position error q ⊖ q_d [rad], (N, nv).
        e2: Velocity error [rad/s], (N, nv).
        controller_state: z, (N, n_states).
        internals: Controller diagnostics by name (σ, s...), each (N, nv).
        state_layout: Named blocks of ``controller_state`` as (start, stop).
        joint_names: Joint names, in velocity order.
        controller: Controller description (name, label, gains).
        scenario: The resolved scenario (``Scenario.to_dict()``).
        fault_onset: First fault onset [s] (inf if none).
        status: ``"completed"`` or ``"diverged"``.
        message: Why a run stopped early (empty otherwise).
        q_measured: What the controller read of q (S24), (N, nq). Not given (no sensor
            faults): a read-only view of ``q`` itself, not a copy.
        v_measured: Likewise for q̇, (N, nv).
        residual: Fault-detection residual r (S25), (N, nv) [N m]; None without a detector.
        kappa_hat: Loss-of-effectiveness estimate κ̂ (S25), (N, nv); None without one.
        detection: The detector's settings and conclusions (threshold, ``detected_at``,
            ``isolated_joints``, ...); empty without a detector.
        feasibility: The torque-feasibility check of the scenario ((S26),
            :meth:`pinftc.feasibility.Feasibility.to_dict`); empty if not computed.
        velocity_limit: The simulated arm's velocity limits (URDF/MJCF) [rad/s or m/s],
            (nv,), for the outcome's speed bound (S28); NaN, inf or 0 = none; None when
            unknown (a result saved before they were kept).
    """

    t: Array
    q: Array
    v: Array
    a: Array
    q_ref: Array
    v_ref: Array
    a_ref: Array
    tau: Array
    tau_applied: Array
    saturated: Array
    e1: Array
    e2: Array
    controller_state: Array
    internals: dict[str, Array] = field(default_factory=dict)
    state_layout: dict[str, tuple[int, int]] = field(default_factory=dict)
    joint_names: tuple[str, ...] = ()
    controller: dict[str, Any] = field(default_factory=dict)
    scenario: dict[str, Any] = field(default_factory=dict)
    fault_onset: float = math.inf
    status: str = "completed"
    message: str = ""
    q_measured: Array | None = field(default=None, repr=False)
    v_measured: Array | None = field(default=None, repr=False)
    feasibility: dict[str, Any] = field(default_factory=dict, repr=False)
    residual: Array | None = field(default=None, repr=False)
    kappa_hat: Array | None = field(default=None, repr=False)
    detection: dict[str, Any] = field(default_factory=dict, repr=False)
    velocity_limit: Array | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        # Without sensor faults the controller read the state itself: views, as copies
        # would double the memory of q and q̇ (read-only: writing one must not edit q).
        if self.q_measured is None:
            self.q_measured = _read_only_view(self.q)
        if self.v_measured is None:
            self.v_measured = _read_only_view(self.v)

    def __repr__(self) -> str:
        # The arrays are long: summarise them instead of printing every sample.
        name = self.controller.get("name", "?")
        span = f"t = {self.t[0]:.4g}..{self.t[-1]:.4g} s" if self.t.size else "no samples"
        return (
            f"Result(controller={name!r}, scenario={self.scenario.get('name', '?')!r}, "
            f"{len(self)} samples, {span}, joints={list(self.joint_names)}, "
            f"status={self.status!r})"
        )

    def __len__(self) -> int:
        return int(self.t.size)

    def state(self, name: str) -> Array:
        """A named block of the controller state, e.g. ``result.state("rho_hat")``.

        Raises:
            KeyError: unknown block (lists the valid ones).
        """
        if name not in self.state_layout:
            raise UnknownNameError("controller state", name, self.state_layout)
        start, stop = self.state_layout[name]
        return self.controller_state[:, start:stop]

    @property
    def detected_at(self) -> float:
        """First detection time [s] (S25); NaN if none or without a detector."""
        value = self.detection.get("detected_at")
        return math.nan if value is None else float(value)

    @property
    def isolated_joints(self) -> tuple[str, ...]:
        """Joints the detector isolated (S25); empty if none."""
        return tuple(self.detection.get("isolated_joints", ()))

    @property
    def rho_hat(self) -> Array:
        """ρ̂ (AFTSMC), shape (N,)."""
        return self.state("rho_hat")[:, 0]

    @property
    def u_sw(self) -> Array:
        """u_sw (AFTSMC), shape (N, nv)."""
        return self.state("u_sw")

    def metrics(self, config: MetricsConfig | None = None) -> Metrics:
        """docs/method.md §8 metrics; parameters default to the scenario's."""
        if config is None:
            params = self.scenario.get("metrics") or {}
            config = MetricsConfig(**params) if params else MetricsConfig()
        metrics = compute_metrics(
            self.t,
            self.e1,
            self.e2,
            self.tau,
            fault_onset=self.fault_onset,
            saturated=self.saturated,
            config=config,
        )
        if not self.detection:
            return metrics
        values = {**metrics.values, **detection_metrics(self.detection)}
        return dataclasses.replace(metrics, values=values)

    def outcome(self, criteria: Criteria | None = None) -> Outcome:
        """Recovered, degraded, not converged or diverged (rule (S28), :mod:`pinftc.outcome`).

        Args:
            criteria: Band and window; default the scenario's (``[criteria]`` of a scenario
                file), else :class:`Criteria`.
        """
        if criteria is None:
            params = self.scenario.get("criteria") or {}
            criteria = Criteria(**params) if params else Criteria()
        return judge(
            self.t,
            self.e1,
            fault_onset=self.fault_onset,
            status=self.status,
            message=self.message,
            criteria=criteria,
            v=self.v,
            velocity_limit=self.velocity_limit,
            joint_names=self.joint_names,
        )

    # ------------------------------------------------------------------ persistence
    def arrays(self) -> dict[str, Array]:
        """Every array, internals prefixed ``internal_``."""
        out = {name: getattr(self, name) for name in (*ARRAY_FIELDS, *MEASURED_FIELDS)}
        for name in ("residual", "kappa_hat"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        out.update({f"internal_{k}": v for k, v in self.internals.items()})
        return out

    def metadata(self) -> dict[str, Any]:
        """Everything but the arrays, JSON-serialisable, metrics included."""
        return {
            "joint_names": list(self.joint_names),
            "controller": self.controller,
            "scenario": self.scenario,
            "fault_onset": None if math.isinf(self.fault_onset) else self.fault_onset,
            "status": self.status,
            "message": self.message,
            "state_layout": {k: list(v) for k, v in self.state_layout.items()},
            "feasibility": self.feasibility,
            "detection": self.detection,
            "velocity_limit": _limits_json(self.velocity_limit),
            "metrics": self.metrics().to_dict(),
            "outcome": self.outcome().to_dict(),
        }

    def save(self, path: str | os.PathLike[str]) -> tuple[Path, Path]:
        """Write ``<path>.npz`` (arrays) and ``<path>.json`` (metrics, scenario) atomically.

        Returns:
            The two paths written.

        Raises:
            OutputError: the folder cannot be written.
        """
        base = Path(path)
        if base.suffix in (".npz", ".json"):
            base = base.with_suffix("")
        npz, meta = _with_extension(base, ".npz"), _with_extension(base, ".json")
        buf = io.BytesIO()
        np.savez_compressed(buf, **self.arrays())  # type: ignore[arg-type]
        atomic_write_bytes(npz, buf.getvalue())
        atomic_write_text(meta, json.dumps(self.metadata(), indent=2, allow_nan=False) + "\n")
        return npz, meta

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Result:
        """Read a result written by :meth:`save` (give either file or the common stem).

        Raises:
            ResultFileError: a file is missing, empty, corrupt, not a result, or its arrays
                do not have the shapes a result has (the message names the file and what
                is wrong).
        """
        base = Path(path)
        if base.suffix in (".npz", ".json"):
            base = base.with_suffix("")
        npz_path = _with_extension(base, ".npz")
        arrays = _read_arrays(npz_path)
        meta_path = _with_extension(base, ".json")
        meta = _read_metadata(meta_path) if meta_path.is_file() else {}
        _check_shapes(npz_path, arrays)
        internals = {
            k[len("internal_") :]: v for k, v in arrays.items() if k.startswith("internal_")
        }
        try:
            onset = meta.get("fault_onset")
            layout = {k: (int(v[0]), int(v[1])) for k, v in meta.get("state_layout", {}).items()}
            return cls(
                **{name: arrays[name] for name in ARRAY_FIELDS},
                internals=internals,
                state_layout=layout,
                joint_names=tuple(str(j) for j in meta.get("joint_names", ())),
                controller=dict(meta.get("controller", {})),
                scenario=dict(meta.get("scenario", {})),
                fault_onset=math.inf if onset is None else float(onset),
                status=str(meta.get("status", "completed")),
                message=str(meta.get("message", "")),
                feasibility=dict(meta.get("feasibility") or {}),
                detection=dict(meta.get("detection") or {}),
                velocity_limit=_limits_from_json(meta.get("velocity_limit")),
                residual=arrays.get("residual"),
                kappa_hat=arrays.get("kappa_hat"),
                q_measured=arrays.get("q_measured"),
                v_measured=arrays.get("v_measured"),
            )
        except (TypeError, ValueError, IndexError, AttributeError) as exc:
            raise _not_a_result(meta_path, f"its metadata is malformed ({exc})") from None


def _limits_json(limits: Array | None) -> list[float | None] | None:
    """Velocity limits as JSON: None for "no limit" entries (NaN, inf)."""
    if limits is None:
        return None
    return [float(x) if math.isfinite(x) else None for x in np.asarray(limits, dtype=float)]


def _limits_from_json(value: Any) -> Array | None:
    """Inverse of :func:`_limits_json`; ValueError for anything but a list of numbers."""
    if value is None:
        return None
    if not isinstance(value, list) or not all(
        x is None or (isinstance(x, (int, float)) and not isinstance(x, bool)) for x in value
    ):
        raise ValueError(f"velocity_limit must be a list of numbers, got {str(value)[:80]!r}")
    return np.array([math.nan if x is None else float(x) for x in value], dtype=float)


def _not_a_result(path: Path, what: str) -> ResultFileError:
    return ResultFileError(str(path), what)


def _read_arrays(npz_path: Path) -> dict[str, Array]:
    if not npz_path.is_file():
        what = "it is a folder" if npz_path.is_dir() else "it does not exist"
        raise _not_a_result(npz_path, what)
    if npz_path.stat().st_size == 0:
        raise _not_a_result(npz_path, "it is empty (0 bytes)")
    try:
        # allow_pickle=False (NumPy's default, stated): a result file never runs code.
        data = np.load(npz_path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise _not_a_result(npz_path, "it holds one array, not an .npz archive")
        with data:
            arrays = {k: np.array(data[k]) for k in data.files}
    except ResultFileError:
        raise
    except Exception as exc:  # noqa: BLE001 - zipfile, zlib, NumPy format errors alike
        raise _not_a_result(
            npz_path, f"it cannot be read as an .npz ({type(exc).__name__}: {exc})"
        ) from None
    missing = [name for name in ARRAY_FIELDS if name not in arrays]
    if missing:
        raise _not_a_result(npz_path, f"the arrays {missing} are missing")
    return arrays


def _read_metadata(meta_path: Path) -> dict[str, Any]:
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise _not_a_result(meta_path, f"it is not readable JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise _not_a_result(meta_path, f"it holds a {type(meta).__name__}, not a JSON object")
    too_deep = nesting_problem(meta)  # before anything rebuilds (recurses into) it
    if too_deep is not None:
        raise _not_a_result(meta_path, f"it {too_deep}")
    return meta


def _check_shapes(npz_path: Path, arrays: dict[str, Array]) -> None:
    """One row per sample in every array; per-joint arrays all as wide as ``v``."""
    t = arrays["t"]
    if t.ndim != 1 or t.dtype.kind != "f":
        raise _not_a_result(npz_path, f"'t' is {t.dtype} of shape {t.shape}, expected (N,) floats")
    n = t.size
    width = arrays["v"].shape[1] if arrays["v"].ndim == 2 else -1
    for name, arr in arrays.items():
        if name == "t" or not (name in ARRAY_FIELDS or name.startswith("internal_")):
            continue  # optional arrays (residual, kappa_hat, ...) keep their own shapes
        if arr.ndim != 2 or arr.shape[0] != n:
            raise _not_a_result(
                npz_path, f"{name!r} has shape {arr.shape}, expected ({n}, columns)"
            )
        per_joint = name in ARRAY_FIELDS and name not in ("q", "controller_state")
        if (per_joint or name.startswith("internal_")) and arr.shape[1] != width:
            raise _not_a_result(
                npz_path, f"{name!r} has {arr.shape[1]} columns, 'v' has {width} (one per joint)"
            )
        if arr.dtype.kind not in "fb":
            raise _not_a_result(npz_path, f"{name!r} has dtype {arr.dtype}, expected numbers")


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def _with_extension(stem: Path, extension: str) -> Path:
    """``stem`` plus ``extension``, keeping any dots in the name ("kappa0.3" -> "kappa0.3.npz")."""
    return stem.with_name(stem.name + extension)


def atomic_write_bytes(path: Path, payload: bytes) -> None:
    """Write ``payload`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
            # mkstemp creates 0600 files; give the result the usual umask-based mode
            os.fchmod(fh.fileno(), 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Text variant of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _read_only_view(array: Array) -> Array:
    view = np.asarray(array).view()
    view.flags.writeable = False
    return view
