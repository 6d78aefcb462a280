"""Desired object motion x_od(t) and its derivatives (MODEL §6, Assumption 4.1).

A family gives the desired velocity ẋ_od(t) in closed form as a CasADi expression; the
acceleration (and the jerk) are its exact derivatives by AD. The position is the integral,
x_od(t) = x_od(0) + ∫₀ᵗ ẋ_od: the paper's motion has no closed form, so the closed loop
carries x_od in its state and integrates it with the same RK4 step (Simpson's rule on a
function of time, error O(dt⁴)); :meth:`DesiredMotion.advance` integrates it by
Gauss–Legendre quadrature for users of the controller step API.

Families (``[desired] type``) and their parameters:
- ``paper``: ẋ_od = [v cos(a sin ωt + ψ), v sin(a sin ωt + ψ), 0, b cos ωt] with
  ``speed`` v = 1, ``heading_amplitude`` a = 1, ``heading_offset`` ψ = π/2,
  ``yaw_amplitude`` b = 1.01, ``frequency`` ω = 1 (the paper's Section 5).
- ``hold``: ẋ_od = 0 (x_od = x0).
- ``line``: ẋ_od = ``velocity`` (constant).
- ``sinusoid``: x_od = x0 + A ∘ (sin(ωt + ϕ) − sin ϕ), ``amplitude`` A, ``frequency`` ω,
  ``phase`` ϕ (per coordinate).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

N = 4

_FAMILIES: dict[str, tuple[dict[str, object], Callable]] = {}


def _family(name: str, defaults: dict[str, object]):
    def register(velocity: Callable):
        _FAMILIES[name] = (defaults, velocity)
        return velocity
    return register


@_family("paper", {"speed": 1.0, "heading_amplitude": 1.0, "heading_offset": float(np.pi / 2),
                   "yaw_amplitude": 1.01, "frequency": 1.0})
def _paper(t, p):
    heading = p["heading_amplitude"] * ca.sin(p["frequency"] * t) + p["heading_offset"]
    return ca.vertcat(p["speed"] * ca.cos(heading), p["speed"] * ca.sin(heading), 0,
                      p["yaw_amplitude"] * ca.cos(p["frequency"] * t))


@_family("hold", {})
def _hold(t, p):
    return ca.SX.zeros(N) + 0 * t


@_family("line", {"velocity": [0.0] * N})
def _line(t, p):
    return p["velocity"] + 0 * t


@_family("sinusoid", {"amplitude": [0.0] * N, "frequency": 1.0, "phase": [0.0] * N})
def _sinusoid(t, p):
    return p["amplitude"] * p["frequency"] * ca.cos(p["frequency"] * t + p["phase"])


def families() -> dict[str, dict[str, object]]:
    """Family name → its parameters and their defaults."""
    return {name: dict(defaults) for name, (defaults, _) in _FAMILIES.items()}


def parameter_size(value: object) -> int:
    return len(value) if isinstance(value, (list, tuple, np.ndarray)) else 1


@dataclass(frozen=True)
class DesiredMotion:
    """One family with values for its parameters and the start x_od(0)."""

    family: str
    parameters: Mapping[str, object]
    x0: tuple[float, ...]

    def vector(self) -> np.ndarray:
        """The parameters as the flat vector the compiled closed loop takes."""
        defaults, _ = _FAMILIES[self.family]
        return np.concatenate([np.atleast_1d(np.asarray(self.parameters[k], dtype=float))
                               for k in defaults] or [np.zeros(0)])

    def vector_size(self) -> int:
        defaults, _ = _FAMILIES[self.family]
        return sum(parameter_size(v) for v in defaults.values())

    def symbolic(self, t: ca.SX, vector: ca.SX) -> tuple[ca.SX, ca.SX]:
        """(ẋ_od, ẍ_od) at time t for the parameter vector (as :meth:`vector` packs it)."""
        defaults, velocity = _FAMILIES[self.family]
        p, offset = {}, 0
        for key, default in defaults.items():
            size = parameter_size(default)
            p[key] = vector[offset:offset + size] if size > 1 else vector[offset]
            offset += size
        v = velocity(t, p)
        return v, ca.jacobian(v, t)

    @cached_property
    def _numeric(self) -> ca.Function:
        t = ca.SX.sym("t")
        v, a = self.symbolic(t, ca.DM(self.vector()))
        return ca.Function("desired", [t], [v, a, ca.jacobian(a, t)])

    def derivatives(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ẋ_od, ẍ_od, x⃛_od) at t."""
        return tuple(np.array(out).ravel() for out in self._numeric(t))

    def advance(self, t0: float, x_od0: np.ndarray, t1: float,
                nodes: int = 8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_od, ẋ_od, ẍ_od) at t1 given x_od(t0): composite Gauss–Legendre quadrature,
        8 nodes per panel of at most 0.25 s (round-off accurate for these families)."""
        xg, wg = np.polynomial.legendre.leggauss(nodes)
        edges = np.linspace(t0, t1, max(1, int(np.ceil(abs(t1 - t0) / 0.25))) + 1)
        position = np.array(x_od0, dtype=float)
        for a, b in zip(edges[:-1], edges[1:]):
            for x, w in zip(xg, wg):
                position = position + (b - a) / 2 * w * self.derivatives((a + b) / 2 + (b - a) / 2 * x)[0]
        v, acc, _ = self.derivatives(t1)
        return position, v, acc
