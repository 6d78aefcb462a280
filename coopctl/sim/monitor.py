"""The checks that stop a run, and the diagnosis a stopped run's message carries.

A run stops at the first record with non-finite values, a state beyond a bound
(divergence), cond(J_e) above a bound (a robot at a singular configuration:
det J_e = −2 d l_2 sin θ_2 for the paper's arm), a closure residual above a bound (the
grippers left their grasp points), a joint beyond its range or faster than its velocity
limit (the robot files' URDF limits) or, for the paper's quasi-velocities, |sin θ_i| below a
bound (their H is singular where a platform heads along X). The diagnosis reports the singularity
indicators at the last good record and names the one nearest its bound — or says that none
was near, so that the loop itself diverged.
"""
from __future__ import annotations

import numpy as np

from collections.abc import Sequence
from dataclasses import dataclass

from coopctl.model.robot import RobotModel
from coopctl.symbolic.layout import Layout

NEAR_SINGULAR_PITCH = 0.1
"""|sin θ_2| below which an arm counts as near its J_e singularity in a diagnosis (cond J_e
mixes metres and radians, so it alone can stay modest while J_e⁻¹ already amplifies
round-off enough to open the closure)."""


@dataclass(frozen=True)
class MonitorLimits:
    """The bounds of the stop checks (module docstring)."""

    max_cond_J_e: float
    max_closure_residual: float
    min_abs_sin_heading: float
    max_state: float


class Monitor:
    """Stop checks on blocks of records (runs × records × entries, or records × entries)."""

    def __init__(self, limits: MonitorLimits, state: Layout, outputs: Layout, robots: Sequence[RobotModel]):
        """``robots``: the team's models (their quasi-velocities, arms and joint limits say
        which checks apply to whom)."""
        self.limits = limits
        self.cond = outputs.slice("cond_J_e")
        self.closure = outputs.slice("closure_residual").start
        # a wheel the model's statics unload needs μ = ∞ (MODEL §10): a fact, not divergence
        self.unbounded = outputs.slice("required_friction")
        starts = [state.robot_slice("q", i).start for i in range(len(robots))]
        paper = [i for i, rob in enumerate(robots) if rob.quasi_velocities == "paper"]
        self.paper_quasi = bool(paper)
        self.heading = np.array([starts[i] + 2 for i in paper], dtype=int)                        # θ_i
        self.pitch = np.array([starts[i] + 4 for i, rob in enumerate(robots) if "fk" in rob.functions],
                              dtype=int)                                                         # θ_i2
        # the joints' ranges and speeds (URDF robots): per joint its index in the state or the
        # outputs, its bounds and its name for the message
        self.joints, self.rates = [], []
        for i, (rob, start) in enumerate(zip(robots, starts)):
            lower, upper = rob.joint_limits()
            for j, name in enumerate(rob.coordinates[3:]):
                if np.isfinite(lower[j]) or np.isfinite(upper[j]):
                    self.joints.append((start + 3 + j, lower[j], upper[j], f"robot[{i}] joint {name}"))
                if np.isfinite(rob.limits.velocity[j]):
                    rate = outputs.robot_slice("zeta_dot", i).start + 2 + j     # ζ̇ = [v, ω, the joints' rates]
                    self.rates.append((rate, rob.limits.velocity[j], f"robot[{i}] joint {name}"))

    def _checks(self, states: np.ndarray, outputs: np.ndarray) -> list[tuple[np.ndarray, str]]:
        """(mask over records, cause) per check; records along the second-to-last axis."""
        mon = self.limits
        finite = np.isfinite(outputs)
        finite[..., self.unbounded] |= outputs[..., self.unbounded] == np.inf
        with np.errstate(invalid="ignore"):
            checks = [
                (~(np.isfinite(states).all(axis=-1) & finite.all(axis=-1)),
                 "non-finite values (the simulation diverged)"),
                (np.abs(states).max(axis=-1) > mon.max_state, f"state beyond {mon.max_state:g} (diverging)"),
                (outputs[..., self.cond].max(axis=-1) > mon.max_cond_J_e,
                 f"cond(J_e) above {mon.max_cond_J_e:g}: a robot reached a singular configuration "
                 "(an arm stretched or folded)"),
                (outputs[..., self.closure] > mon.max_closure_residual,
                 f"closure residual above {mon.max_closure_residual:g}: the grippers left their "
                 "grasp points"),
            ]
            if self.paper_quasi:
                checks.append((np.abs(np.sin(states[..., self.heading])).min(axis=-1) < mon.min_abs_sin_heading,
                               f"|sin θ_i| below {mon.min_abs_sin_heading:g}: the paper's quasi-velocities "
                               "[ẏ, θ̇] are singular where a platform heads along X"))
            for index, lower, upper, name in self.joints:
                value = states[..., index]
                checks.append((value < lower, f"{name} below its lower limit {lower:g}"))
                checks.append((value > upper, f"{name} above its upper limit {upper:g}"))
            for index, bound, name in self.rates:
                checks.append((np.abs(outputs[..., index]) > bound, f"{name} faster than its velocity limit {bound:g}"))
        return checks

    def first_problems(self, states: np.ndarray, outputs: np.ndarray) -> list[tuple[int, str] | None]:
        """Per run (first axis), the index and cause of the first record that must stop it."""
        found: list[tuple[int, str] | None] = [None] * states.shape[0]
        for mask, cause in self._checks(states, outputs):
            for run in np.flatnonzero(mask.any(axis=1)):
                index = int(np.argmax(mask[run]))
                if found[run] is None or index < found[run][0]:
                    found[run] = (index, cause)
        return found

    def diagnosis(self, state: np.ndarray, output: np.ndarray, at_start: bool) -> str:
        """The singularity indicators at a record (the last good one, or the initial state
        when the run stopped there) and which of them, if any, was near its bound."""
        mon = self.limits
        cond = float(np.nanmax(output[self.cond])) if np.isfinite(output[self.cond]).any() else np.nan
        sin_pitch = float(np.abs(np.sin(state[self.pitch])).min()) if len(self.pitch) else np.inf
        where = "at the initial state" if at_start else "at the last good step"
        parts = [f"cond(J_e) = {cond:.3g} (bound {mon.max_cond_J_e:g})"]
        if len(self.pitch):
            parts.append(f"min |sin θ_2| = {sin_pitch:.3g}")
        near = []
        if (np.isfinite(cond) and cond > 1e-2 * mon.max_cond_J_e) or sin_pitch < NEAR_SINGULAR_PITCH:
            near.append("a robot's arm is close to its J_e singularity"
                        + (" (sin θ_2 = 0)" if sin_pitch < NEAR_SINGULAR_PITCH else ""))
        if self.paper_quasi:
            sin_heading = float(np.abs(np.sin(state[self.heading])).min())
            parts.append(f"min |sin θ_i| = {sin_heading:.3g} (bound {mon.min_abs_sin_heading:g})")
            if sin_heading < 2 * mon.min_abs_sin_heading:
                near.insert(0, "a platform heads close to the X axis, where the paper's "
                               "quasi-velocities are singular")
        verdict = ("; ".join(near) if near else
                   "no singularity indicator was near its bound, so the closed loop itself "
                   "diverged (a step dt too long for the gains, or gains too high)")
        return f"{where} {', '.join(parts)}: {verdict}"
