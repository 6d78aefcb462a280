"""The metrics of a run, accumulated chunk by chunk over every step (not only the recorded
ones), for one run or many at once.

Peaks are maxima, RMS values root-mean-squares over the records of a time window; records
at or after a run's stop do not count. ``e_o`` is the object tracking error (its position
part in metres, its orientation as the angle from the desired orientation), ``e_I`` the
internal-force error λ_I − λ_Id, τ the wheel and joint torques, and the saturation fraction
the share of the steps at which an actuator asked for more than its limit. The required
wheel friction is the least μ that holds each robot's wheels on the ground without slip
(MODEL §10): the model plant's from its traction statics, MuJoCo's its contacts' |f_t|/f_n.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopctl.symbolic.layout import Layout

WINDOW_TOLERANCE = 1e-12
"""Records at t ≤ end + this count into a window ending at ``end`` (t_k = k·dt rounds)."""


@dataclass(frozen=True)
class Windows:
    """The time windows of the metrics of one run."""

    duration: float
    window: tuple[float, float]       # of max_e_o_window, rms_e_o_window
    settle: float = 1.0               # the "after 1 s" metrics skip the start-up peaks


class Peak:
    """Running maximum over the records of a mask, per run (NaN until a record counts)."""

    def __init__(self, runs: int, shape: tuple[int, ...] = ()):
        self.value = np.full((runs, *shape), -np.inf)

    def add(self, values: np.ndarray, mask: np.ndarray) -> None:
        """``values`` runs × records × shape, ``mask`` runs × records."""
        masked = np.where(mask.reshape(*mask.shape, *(1,) * (values.ndim - 2)), values, -np.inf)
        self.value = np.maximum(self.value, masked.max(axis=1, initial=-np.inf))

    def result(self) -> np.ndarray:
        return np.where(np.isfinite(self.value), self.value, np.nan)


class _Rms:
    def __init__(self, runs: int):
        self.sum = np.zeros(runs)
        self.count = np.zeros(runs, dtype=np.int64)

    def add(self, values: np.ndarray, mask: np.ndarray) -> None:
        self.sum += np.where(mask, values ** 2, 0.0).sum(axis=1)
        self.count += mask.sum(axis=1)

    def result(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.count > 0, np.sqrt(self.sum / np.maximum(self.count, 1)), np.nan)


class RunMetrics:
    """Accumulates the metrics of ``runs`` runs from chunks of records."""

    def __init__(self, runs: int, windows: Windows, state: Layout, outputs: Layout, m: int):
        self.windows = windows
        self.m = m
        self._e_o, self._lam, self._lam_d = (outputs.slice(b) for b in ("e_o", "lambda_I", "lambda_Id"))
        self._tau, self._closure = outputs.slice("tau"), outputs.slice("closure_residual")
        self._torques = outputs.robot_sizes["tau"]
        self._orientation, self._cond = outputs.slice("orientation_error"), outputs.slice("cond_J_e")
        self._saturated = outputs.slice("saturated") if "saturated" in outputs.blocks else None
        self._heading = np.array([state.robot_slice("q", i).start + 2 for i in range(m)])     # θ_i
        self.e_o_half, self.e_o_window = Peak(runs), Peak(runs)
        self.rms_half, self.rms_window = _Rms(runs), _Rms(runs)
        self.position_window, self.orientation_window = Peak(runs), Peak(runs)
        self.rms_position, self.rms_orientation = _Rms(runs), _Rms(runs)
        self.e_I, self.e_I_settled = Peak(runs), Peak(runs)
        torques = sum(self._torques)
        self.tau, self.tau_settled = Peak(runs, (torques,)), Peak(runs, (torques,))
        self.saturated_steps, self.steps = np.zeros((runs, torques)), np.zeros(runs)
        self.closure, self.cond = Peak(runs), Peak(runs)
        self._friction = outputs.slice("required_friction")
        self.friction = Peak(runs, (m,))
        self.sin_heading = Peak(runs)               # of −|sin θ_i|: a running minimum

    def add(self, t: np.ndarray, states: np.ndarray, outputs: np.ndarray,
            valid: np.ndarray) -> None:
        """Records at times ``t`` (k,), ``states`` and ``outputs`` runs × k × entries, ``valid``
        runs × k (False at and after a run's stop)."""
        with np.errstate(over="ignore", invalid="ignore"):     # records past a stop may overflow
            self._add(t, states, outputs, valid)

    def _add(self, t: np.ndarray, states: np.ndarray, outputs: np.ndarray, valid: np.ndarray) -> None:
        w = self.windows
        start, end = w.window
        half = valid & (t >= w.duration / 2)
        window = valid & (t >= start) & (t <= end + WINDOW_TOLERANCE)
        settled = valid & (t >= w.settle)
        e_o = np.linalg.norm(outputs[..., self._e_o], axis=-1)
        position = np.linalg.norm(outputs[..., self._e_o][..., :3], axis=-1)
        orientation = outputs[..., self._orientation][..., 0]
        e_I = np.linalg.norm(outputs[..., self._lam] - outputs[..., self._lam_d], axis=-1)
        tau = np.abs(outputs[..., self._tau])
        self.e_o_half.add(e_o, half)
        self.rms_half.add(e_o, half)
        self.e_o_window.add(e_o, window)
        self.rms_window.add(e_o, window)
        self.position_window.add(position, window)
        self.rms_position.add(position, window)
        self.orientation_window.add(orientation, window)
        self.rms_orientation.add(orientation, window)
        self.steps += valid.sum(axis=1)
        if self._saturated is not None:
            self.saturated_steps += np.where(valid[..., None], outputs[..., self._saturated] > 0.5, 0).sum(axis=1)
        self.e_I.add(e_I, valid)
        self.e_I_settled.add(e_I, settled)
        self.tau.add(tau, valid)
        self.tau_settled.add(tau, settled)
        self.closure.add(outputs[..., self._closure][..., 0], valid)
        self.cond.add(outputs[..., self._cond].max(axis=-1), valid)
        self.friction.add(outputs[..., self._friction], valid)
        self.sin_heading.add(-np.abs(np.sin(states[..., self._heading])).min(axis=-1), valid)

    def summary(self, run: int = 0) -> dict[str, object]:
        """The metrics of one run as plain numbers (None where no record counted)."""
        def number(value):
            return None if not np.isfinite(value) else float(value)

        def robots(values):
            if not np.all(np.isfinite(values)):
                return None
            starts = np.cumsum([0, *self._torques])   # torques are stacked robot by robot
            return [values[a:b].tolist() for a, b in zip(starts[:-1], starts[1:])]
        fractions = self.saturated_steps[run] / max(self.steps[run], 1)
        return {
            "max_e_o_last_half": number(self.e_o_half.result()[run]),
            "rms_e_o_last_half": number(self.rms_half.result()[run]),
            "max_e_o_window": number(self.e_o_window.result()[run]),
            "rms_e_o_window": number(self.rms_window.result()[run]),
            "max_position_error_window": number(self.position_window.result()[run]),
            "rms_position_error_window": number(self.rms_position.result()[run]),
            "max_orientation_error_window": number(self.orientation_window.result()[run]),
            "rms_orientation_error_window": number(self.rms_orientation.result()[run]),
            "max_e_I_after_1s": number(self.e_I_settled.result()[run]),
            "max_saturation_fraction": float(fractions.max()) if fractions.size else 0.0,
            "saturation_fraction": robots(fractions),
            "max_e_I": number(self.e_I.result()[run]),
            "max_abs_tau": robots(self.tau.result()[run]),
            "max_abs_tau_after_1s": robots(self.tau_settled.result()[run]),
            "max_closure_residual": number(self.closure.result()[run]),
            "max_cond_J_e": number(self.cond.result()[run]),
            "min_abs_sin_heading": number(-self.sin_heading.result()[run]),
            "required_wheel_friction": self.required_friction(run),
        }

    def required_friction(self, run: int = 0) -> list[float | None] | None:
        """Each robot's largest required wheel μ (MODEL §10); None for a robot whose wheel
        would lift (its load not positive: no μ holds it), and for all if no record counted."""
        peak = self.friction.value[run]
        if np.isneginf(peak).any():
            return None
        return [float(v) if np.isfinite(v) else None for v in peak]

    def sweep_metrics(self) -> dict[str, np.ndarray]:
        """The per-run metrics of a sweep (one number per run)."""
        return {"max_e_o_window": self.e_o_window.result(),
                "rms_e_o_window": self.rms_window.result(),
                "max_e_I_after_1s": self.e_I_settled.result(),
                "max_abs_tau_after_1s": self.tau_settled.result().max(axis=1)}
