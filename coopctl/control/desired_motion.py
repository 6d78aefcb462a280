"""Desired object motion x_od(t) and its derivatives (MODEL §6, Assumption 4.1).

A family gives the desired velocity ẋ_od(t) in closed form as a CasADi expression; the
acceleration (and the jerk) are its exact derivatives by AD. The position is the integral,
x_od(t) = x_od(0) + ∫₀ᵗ ẋ_od: the paper's motion has no closed form, so the closed loop
carries x_od in its state and integrates it with the same RK4 step (Simpson's rule on a
function of time, error O(dt⁴)); the controller step API integrates it in its compiled
step by Gauss–Legendre quadrature from the previous call's time
(:meth:`DesiredMotion.gauss_legendre_panel`, accurate to round-off on panels of at most
:meth:`DesiredMotion.panel_length`).

Families (``[desired] type``) and their parameters:
- ``paper``: ẋ_od = [v cos(a sin ωt + ψ), v sin(a sin ωt + ψ), 0, b cos ωt] with
  ``speed`` v = 1, ``heading_amplitude`` a = 1, ``heading_offset`` ψ = π/2,
  ``yaw_amplitude`` b = 1.01, ``frequency`` ω = 1 (the paper's Section 5).
- ``hold``: ẋ_od = 0 (x_od = x0).
- ``line``: ẋ_od = ``velocity`` (constant).
- ``sinusoid``: x_od = x0 + A ∘ (sin(ωt + ϕ) − sin ϕ), ``amplitude`` A, ``frequency`` ω,
  ``phase`` ϕ (per coordinate).

A start from rest (``[desired] start`` τ > 0) runs the family's motion on a warped clock,
x_od(t) = x_od^family(σ(t)) with σ̇ = 1 − exp(−(t/τ)²), σ(t) = t − τ (√π/2) erf(t/τ): the
motion (tilt included) starts at rest with zero acceleration, reaches 99 % of the family's
speed by t ≈ 2.1 τ and then runs τ√π/2 behind it; analytic, so the quadrature below stays
round-off accurate (its panel at most τ/4). A robot starts at rest: the family's velocity at
t = 0 would be a step, which asks for an unbounded force (MODEL §10: the traction it needs).

A ``spatial6`` object's desired orientation adds a tilt to the family's yaw φ_d:
R_d = R_z(φ_d) R_x(ϑ_t(t)), ϑ_t = offset + amplitude · sin(frequency · t + phase) about the
object's long axis (``[desired] tilt``; held when its amplitude is 0), in closed form with
ω_d = [ϑ̇_t cos φ_d, ϑ̇_t sin φ_d, φ̇_d] and its derivative (MODEL §11).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

N = 4
TILT = ("offset", "amplitude", "frequency", "phase")
"""The tilt's parameters [rad, rad, rad/s, rad], in their order in the parameter vector."""

PANEL = 0.25
"""Longest Gauss–Legendre panel [s] of the controller's desired motion."""
GAUSS_LEGENDRE_NODES = 8
"""Nodes per panel: exact for polynomials of degree 15; on a panel of length h the error on
a component of angular frequency ω is ≈ 2e-23 (ωh)¹⁶ relative, round-off for ωh ≤ 2."""

_FAMILIES: dict[str, tuple[dict[str, object], Callable, Callable]] = {}


def _family(name: str, defaults: dict[str, object], rate: Callable[[Mapping[str, object]], float]):
    """Register a family: its parameters' defaults, its velocity ẋ_od(t, parameters) and
    ``rate``, a bound on the angular frequencies [rad/s] in ẋ_od (what sets the panel)."""
    def register(velocity: Callable):
        _FAMILIES[name] = (defaults, velocity, rate)
        return velocity
    return register


@_family("paper", {"speed": 1.0, "heading_amplitude": 1.0, "heading_offset": float(np.pi / 2),
                   "yaw_amplitude": 1.01, "frequency": 1.0},
         rate=lambda p: abs(p["frequency"]) * (1 + abs(p["heading_amplitude"])))
def _paper(t, p):
    heading = p["heading_amplitude"] * ca.sin(p["frequency"] * t) + p["heading_offset"]
    return ca.vertcat(p["speed"] * ca.cos(heading), p["speed"] * ca.sin(heading), 0,
                      p["yaw_amplitude"] * ca.cos(p["frequency"] * t))


@_family("hold", {}, rate=lambda p: 0.0)
def _hold(t, p):
    return ca.SX.zeros(N) + 0 * t


@_family("line", {"velocity": [0.0] * N}, rate=lambda p: 0.0)
def _line(t, p):
    return p["velocity"] + 0 * t


@_family("sinusoid", {"amplitude": [0.0] * N, "frequency": 1.0, "phase": [0.0] * N},
         rate=lambda p: abs(p["frequency"]))
def _sinusoid(t, p):
    return p["amplitude"] * p["frequency"] * ca.cos(p["frequency"] * t + p["phase"])


def families() -> dict[str, dict[str, object]]:
    """Family name → its parameters and their defaults."""
    return {name: dict(defaults) for name, (defaults, _, _) in _FAMILIES.items()}


def parameter_size(value: object) -> int:
    return len(value) if isinstance(value, (list, tuple, np.ndarray)) else 1


@dataclass(frozen=True)
class DesiredMotion:
    """One family with values for its parameters and the start x_od(0)."""

    family: str
    parameters: Mapping[str, object]
    x0: tuple[float, ...]
    tilt: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    start: float = 0.0
    """τ [s] of the start from rest (module docstring); 0: the family's motion from t = 0."""

    def vector(self) -> np.ndarray:
        """The parameters as the flat vector the compiled closed loop takes: the family's,
        then the tilt's (:data:`TILT`), then the start's τ."""
        defaults = _FAMILIES[self.family][0]
        return np.concatenate([np.atleast_1d(np.asarray(self.parameters[k], dtype=float))
                               for k in defaults] + [np.asarray(self.tilt, dtype=float), [float(self.start)]])

    def _family_size(self) -> int:
        defaults = _FAMILIES[self.family][0]
        return sum(parameter_size(v) for v in defaults.values())

    def vector_size(self) -> int:
        return self._family_size() + len(TILT) + 1

    def _start(self, vector: ca.SX) -> ca.SX:
        return vector[self._family_size() + len(TILT)]

    def clock(self, t: ca.SX, vector: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """σ(t), σ̇, σ̈ of the start from rest (module docstring); (t, 1, 0) when τ = 0."""
        tau = self._start(vector)
        ramp = tau > 0
        safe = ca.if_else(ramp, tau, 1)
        u = t / safe
        gauss = ca.exp(-u * u)
        return (ca.if_else(ramp, t - safe * np.sqrt(np.pi) / 2 * ca.erf(u), t), ca.if_else(ramp, 1 - gauss, 1),
                ca.if_else(ramp, 2 * u / safe * gauss, 0))

    def tilt_angle(self, t: ca.SX, vector: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """ϑ_t(σ(t)) and its first two time derivatives, in closed form."""
        offset, amplitude, frequency, phase = (vector[self._family_size() + i] for i in range(len(TILT)))
        sigma, sigma_rate, sigma_acceleration = self.clock(t, vector)
        angle = frequency * sigma + phase
        rate, acceleration = amplitude * frequency * ca.cos(angle), -amplitude * frequency ** 2 * ca.sin(angle)
        return (offset + amplitude * ca.sin(angle), rate * sigma_rate,
                acceleration * sigma_rate ** 2 + rate * sigma_acceleration)

    def initial_pose(self, spatial: bool) -> np.ndarray:
        """The desired pose at t = 0: x0, or for spatial6 [p; quaternion of R_z(φ) R_x(ϑ_t(0))]."""
        if not spatial:
            return np.array(self.x0, dtype=float)
        t = ca.SX.sym("t")
        pose, _, _ = self.spatial(t, ca.DM(self.x0), ca.DM(self.vector()))
        return np.array(ca.Function("pose", [t], [pose])(0.0)).ravel()

    def spatial(self, t: ca.SX, x_od: ca.SX, vector: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """The ``spatial6`` desired motion at t from the family's x_od = [p; φ]: the pose
        [p; quaternion of R_z(φ) R_x(ϑ_t)], the twist [ṗ; ω_d] and its rate (module docstring)."""
        xdot, xddot = self.symbolic(t, vector)
        tilt, tilt_rate, tilt_acceleration = self.tilt_angle(t, vector)
        phi, phi_rate, phi_acceleration = x_od[3], xdot[3], xddot[3]
        c, s = ca.cos(phi / 2), ca.sin(phi / 2)
        ct, st = ca.cos(tilt / 2), ca.sin(tilt / 2)
        pose = ca.vertcat(x_od[:3], c * ct, c * st, s * st, s * ct)
        cos, sin = ca.cos(phi), ca.sin(phi)
        omega = ca.vertcat(tilt_rate * cos, tilt_rate * sin, phi_rate)
        omega_dot = ca.vertcat(tilt_acceleration * cos - tilt_rate * phi_rate * sin,
                               tilt_acceleration * sin + tilt_rate * phi_rate * cos, phi_acceleration)
        return pose, ca.vertcat(xdot[:3], omega), ca.vertcat(xddot[:3], omega_dot)

    def _unpacked(self, vector: ca.SX) -> dict[str, ca.SX]:
        """The family's parameters, by name, as entries of the vector :meth:`vector` packs."""
        p, offset = {}, 0
        for key, default in _FAMILIES[self.family][0].items():
            size = parameter_size(default)
            p[key] = vector[offset:offset + size] if size > 1 else vector[offset]
            offset += size
        return p

    def velocity(self, t: ca.SX, vector: ca.SX) -> ca.SX:
        """ẋ_od at time t for the parameter vector (as :meth:`vector` packs it): σ̇ times the
        family's velocity at σ(t)."""
        sigma, sigma_rate, _ = self.clock(t, vector)
        return sigma_rate * _FAMILIES[self.family][1](sigma, self._unpacked(vector))

    def symbolic(self, t: ca.SX, vector: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(ẋ_od, ẍ_od) at time t for the parameter vector (as :meth:`vector` packs it)."""
        v = self.velocity(t, vector)
        return v, ca.jacobian(v, t)

    def gauss_legendre_panel(self, t0: ca.SX, x_od0: ca.SX, t1: ca.SX, vector: ca.SX) -> ca.SX:
        """x_od(t1) = x_od(t0) + ∫ ẋ_od over [t0, t1] (either direction) by one panel of
        :data:`GAUSS_LEGENDRE_NODES`-node Gauss–Legendre quadrature: round-off accurate
        while |t1 − t0| ≤ :meth:`panel_length`."""
        nodes, weights = np.polynomial.legendre.leggauss(GAUSS_LEGENDRE_NODES)
        position = x_od0
        for node, weight in zip(nodes, weights):
            t = (t0 + t1) / 2 + (t1 - t0) / 2 * node
            position = position + (t1 - t0) / 2 * weight * self.velocity(t, vector)
        return position

    def panel_length(self, vector: ca.SX) -> ca.SX:
        """The longest panel [s] for the parameter vector: :data:`PANEL`, shorter for fast
        motions (ω h ≤ 2 for the family's largest angular frequency ω) — an expression of
        the parameters, so that a controller whose parameters change at run time (the
        exported C) finds its panel as the Python controller does, from the same code."""
        tau = self._start(vector)
        ramp = ca.if_else(tau > 0, 8 / ca.if_else(tau > 0, tau, 1), 0)      # the panel at most τ/4
        rate = _FAMILIES[self.family][2](self._unpacked(vector)) + ramp
        return 2 / ca.fmax(rate, 2 / PANEL)

    @cached_property
    def _numeric(self) -> ca.Function:
        t = ca.SX.sym("t")
        v, a = self.symbolic(t, ca.DM(self.vector()))
        return ca.Function("desired", [t], [v, a, ca.jacobian(a, t)])

    def derivatives(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ẋ_od, ẍ_od, x⃛_od) at t."""
        return tuple(np.array(out).ravel() for out in self._numeric(t))
