"""Identification in one call: logs → filtered samples → stacked equations → OLS and WLS → the
physically consistent fit (when cvxpy is installed) → the held-out torque residual against
the nominal model's (:mod:`coopctl.studies.identify`).

Held-out logs are given, or, without them, the last :data:`HOLDOUT_SHARE` of every log is
held out (and the rest fitted). The standard parameters of the result (what a robot file is
written with) are the consistent fit's; without it, the least change of the robot file's
parameters that has the weighted estimate's base parameters (which may be unphysical: then no
robot file is written).
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopctl.model.robot import RobotModel
from coopctl.model_format.errors import InputError
from coopctl.studies.identify import consistent as lmi
from coopctl.studies.identify.filtering import DEFAULT_CUTOFF, filtered
from coopctl.studies.identify.least_squares import Fit, fit
from coopctl.studies.identify.logs import RobotLog
from coopctl.studies.identify.regression import Equations, equations
from coopctl.studies.identify.validation import torque_rms

HOLDOUT_SHARE = 0.25


@dataclass(frozen=True)
class Identification:
    """What identification found (module docstring): the base parameters' names and nominal
    values, the OLS and WLS fits, the consistent fit (None, and why, without it), the
    standard parameters of the result, the held-out torque RMS per actuator of the weighted
    estimate, of the result and of the nominal model, the held-out samples' times and
    equations (for the figure), and the seconds each stage took."""

    robot: str
    base_names: list[str]
    nominal: np.ndarray
    ols: Fit
    wls: Fit
    consistent: lmi.ConsistentFit | None
    consistent_note: str | None
    standard: np.ndarray
    heldout_rms_wls: np.ndarray
    heldout_rms: np.ndarray
    nominal_rms: np.ndarray
    heldout_t: np.ndarray
    heldout: Equations
    fitted_samples: int
    cutoff: float
    seconds: dict[str, float]

    @property
    def base(self) -> np.ndarray:
        """The base parameters of the result."""
        return self.consistent.base if self.consistent is not None else self.wls.estimate


def split(logs: Sequence[RobotLog], heldout: Sequence[RobotLog]) -> tuple[list[RobotLog], list[RobotLog]]:
    """The logs to fit and to validate on (module docstring)."""
    if heldout:
        return list(logs), list(heldout)
    cuts = [int(round(log.t.size * (1 - HOLDOUT_SHARE))) for log in logs]
    return ([log.rows(0, cut) for log, cut in zip(logs, cuts)],
            [log.rows(cut, log.t.size) for log, cut in zip(logs, cuts)])


def identify(rob: RobotModel, logs: Sequence[RobotLog], heldout: Sequence[RobotLog] = (),
             cutoff: float = DEFAULT_CUTOFF, consistent: bool = True, form: lmi.Form = lmi.Form()) -> Identification:
    """Identify ``rob``'s base parameters from ``logs``, validated on ``heldout`` (module
    docstring); ``consistent`` False skips the LMI, and without cvxpy it is skipped with a note.
    The standard parameters of the result are of ``form`` (what the robot file can state)."""
    start = time.perf_counter()
    seconds: dict[str, float] = {}

    def lap(stage: str) -> None:
        seconds[stage] = time.perf_counter() - start - sum(seconds.values())

    fitted, validated = split(logs, heldout)
    sources = ", ".join(str(log.source) for log in logs)
    eq = equations(rob, [filtered(log, cutoff) for log in fitted])
    lap("equations")
    ols = fit(eq, rob.base_names, sources, weighted=False)
    wls = fit(eq, rob.base_names, sources, weighted=True)
    lap("least_squares")
    found, note = None, None
    if not consistent:
        note = "not asked for"
    elif not lmi.available():
        note = lmi.INSTALL_HINT
    else:
        found = lmi.consistent_fit(rob, wls, form=form)
        lap("consistent")
    held = [filtered(log, cutoff) for log in validated]
    if not held:
        raise InputError(sources, None, "no held-out samples to validate on")
    check = equations(rob, held)
    nominal = rob.to_base(rob.standard_defaults())
    standard = found.standard if found is not None else lmi.least_change(rob, wls.estimate, form=form)
    result = Identification(
        robot=rob.name, base_names=list(rob.base_names), nominal=nominal, ols=ols, wls=wls, consistent=found,
        consistent_note=note, standard=standard,
        heldout_rms_wls=torque_rms(check, wls.estimate),
        heldout_rms=torque_rms(check, found.base if found is not None else wls.estimate),
        nominal_rms=torque_rms(check, nominal), heldout_t=np.concatenate([log.t for log in held]), heldout=check,
        fitted_samples=eq.samples, cutoff=cutoff, seconds=seconds)
    lap("validation")
    seconds["total"] = time.perf_counter() - start
    return result
