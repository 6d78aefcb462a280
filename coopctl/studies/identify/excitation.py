"""Excitation trajectories for one robot: finite Fourier series of the base's v, ω and of every
joint (Swevers et al. 1997), optimised for the condition number of the stacked regressor
within the robot's limits, and their file — a scenario for one robot and no object that
``coopctl drive`` runs on either plant.

Every quasi-velocity c (v, ω, then the joints' rates, MODEL §9) is a Fourier series of period
T = 2π/ω_f with L harmonics and no mean,

    ζ̇_c(t) = Σ_l a_cl cos(l ω_f t) + b_cl sin(l ω_f t),

so that the heading and each joint, q_c = q̄_c + Σ_l (a_cl sin(l ω_f t) − b_cl cos(l ω_f t)) / (l ω_f),
oscillate about an offset q̄_c (the heading's 0) and the motion is periodic. The trajectory is
kept within the limits by construction: each joint's offset inside its range less
:data:`RANGE_MARGIN`, its series' bounds Σ_l |c_l|/(l ω_f) and Σ_l |c_l| within the range and
:data:`VELOCITY_SHARE` of its velocity limit (each channel scaled down when not), the wheels'
spin rates within that share of their limit and the base's speed, turn rate and
accelerations within :data:`BASE_LIMITS` (the traction a tyre gives, MODEL §10). The torques
of the nominal model along the trajectory must stay within :data:`TORQUE_SHARE` of the effort
limits (the rest is the tracking law's), a penalty of the objective.

The objective is log₁₀ of the condition number of the regressor Y(q, ζ̇, ζ̇, ζ̈) stacked over
:data:`SAMPLES` instants of one period, its columns scaled to unit norm (the parameters' units
factored out, as :mod:`.least_squares` reports it). It is minimised by a (1+1) evolution
strategy with the 1/5 success rule from the best of :data:`STARTS` random draws, all from one
seeded generator: ``coopctl excite`` gives the same trajectory for the same seed.
"""
from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from coopctl.model.body_tree import body_tree
from coopctl.model.robot import RobotModel
from coopctl.model_format.errors import InputError
from coopctl.studies.identify.regression import mapped
from coopctl.studies.identify.toml_text import toml_text

KIND = "excitation"
HEADER = "written by coopctl excite"
RANGE_MARGIN = 0.05
"""Fraction of each joint's range kept clear at both ends."""
VELOCITY_SHARE = 0.8
"""Fraction of a joint's (and a wheel's) velocity limit a trajectory may use."""
TORQUE_SHARE = 0.8
"""Fraction of an effort limit the nominal model's torques may use."""
BASE_LIMITS = {"v": 0.5, "omega": 1.0, "v_dot": 0.5, "omega_dot": 1.0}
"""m/s, rad/s, m/s², rad/s²: the base's motion; at 0.5 m/s² a platform needs a friction
coefficient of 0.05 plus what turning adds (MODEL §10), well within a tyre's ≈ 1."""
UNBOUNDED_RANGE = math.pi
"""rad: the half range a joint without position limits is given."""
SAMPLES = 128
STARTS = 32
PENALTY = 100.0
DEFAULTS = {"duration": 60.0, "dt": 0.001, "period": 10.0, "harmonics": 5, "iterations": 500, "seed": 0}
GAINS = {"natural_frequency": 10.0, "damping_ratio": 1.0}
"""The tracking law's (:mod:`.drive`): ω_n [rad/s] and ζ of the computed-torque error dynamics."""


@dataclass(frozen=True)
class Excitation:
    """A periodic excitation of one robot (module docstring): period [s], coefficients
    ``a``, ``b`` (n_ζ × L: rows v, ω, joints), joint offsets q̄ (n − 3), the run's duration and
    step, the tracking law's gains, and the robot file it is for (None: not from a file)."""

    robot: str
    period: float
    a: np.ndarray
    b: np.ndarray
    offsets: np.ndarray
    duration: float = DEFAULTS["duration"]
    dt: float = DEFAULTS["dt"]
    natural_frequency: float = GAINS["natural_frequency"]
    damping_ratio: float = GAINS["damping_ratio"]
    robot_file: Path | None = None

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    def series(self, t):
        """q_d (x, y at 0), ζ̇_d and ζ̈_d (columns) at the row of times ``t`` (1 × N): CasADi
        numbers (DM) or symbols (MX, SX), one definition for the optimiser, the tracking law
        and the plants."""
        w = 2 * math.pi / self.period * np.arange(1, self.harmonics + 1)
        C, S = ca.cos(ca.mtimes(ca.DM(w), t)), ca.sin(ca.mtimes(ca.DM(w), t))
        rates = ca.mtimes(ca.DM(self.a), C) + ca.mtimes(ca.DM(self.b), S)
        accelerations = ca.mtimes(ca.DM(self.b * w), C) - ca.mtimes(ca.DM(self.a * w), S)
        angles = (ca.mtimes(ca.DM(self.a[1:] / w), S) - ca.mtimes(ca.DM(self.b[1:] / w), C)
                  + ca.repmat(ca.DM(np.r_[0.0, self.offsets]), 1, t.shape[1]))
        return ca.vertcat(ca.DM.zeros(2, t.shape[1]), angles), rates, accelerations

    def desired(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`series` at the times ``t`` as arrays, samples × entries."""
        row = ca.DM(np.atleast_1d(np.asarray(t, dtype=float))[None, :])
        q, rates, accelerations = self.series(row)
        return np.array(q).T, np.array(rates).T, np.array(accelerations).T


def _bounds(exc: Excitation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per channel the series' bounds on |q − q̄|, |ζ̇| and |ζ̈|."""
    w = 2 * math.pi / exc.period * np.arange(1, exc.harmonics + 1)
    size = np.hypot(exc.a, exc.b)
    return (size / w).sum(axis=1), size.sum(axis=1), (size * w).sum(axis=1)


@dataclass(frozen=True)
class Limits:
    """What an excitation of one robot must respect: the joints' ranges (less the margin) and
    velocities, the base's limits, the wheels' spin-rate map and limit, the efforts."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    wheel_rates: np.ndarray
    wheel_speed: float
    effort: np.ndarray

    @staticmethod
    def of(rob: RobotModel) -> Limits:
        lim = rob.limits
        lower = np.where(np.isfinite(lim.lower), lim.lower, -UNBOUNDED_RANGE)
        upper = np.where(np.isfinite(lim.upper), lim.upper, UNBOUNDED_RANGE)
        margin = RANGE_MARGIN * (upper - lower)
        return Limits(lower + margin, upper - margin, lim.velocity, body_tree(rob).wheel_rates(),
                      lim.wheel_speed, lim.effort)

    def feasible(self, exc: Excitation) -> Excitation:
        """``exc`` with its offsets inside the ranges and each channel scaled down until its
        bounds hold (module docstring)."""
        offsets = np.clip(exc.offsets, self.lower, self.upper)
        position, rate, acceleration = _bounds(Excitation(exc.robot, exc.period, exc.a, exc.b, offsets))
        room = np.minimum(offsets - self.lower, self.upper - offsets)
        with np.errstate(divide="ignore", invalid="ignore"):
            joints = np.minimum.reduce([np.ones_like(room), room / position[2:],
                                        VELOCITY_SHARE * self.velocity / rate[2:]])
            base = np.array([min(1.0, BASE_LIMITS["v"] / rate[0], BASE_LIMITS["v_dot"] / acceleration[0]),
                             min(1.0, BASE_LIMITS["omega"] / rate[1], BASE_LIMITS["omega_dot"] / acceleration[1])])
            wheels = np.abs(self.wheel_rates) @ (base * rate[:2])
            base *= min(1.0, VELOCITY_SHARE * self.wheel_speed / wheels.max())
        scale = np.nan_to_num(np.r_[base, joints], nan=1.0, posinf=1.0)[:, None]
        return Excitation(exc.robot, exc.period, exc.a * scale, exc.b * scale, offsets, exc.duration, exc.dt,
                          exc.natural_frequency, exc.damping_ratio, exc.robot_file)


@dataclass(frozen=True)
class Quality:
    """An excitation's condition number (scaled columns) and the largest share of an effort
    limit its nominal torques use (per torque)."""

    condition_number: float
    torque_share: np.ndarray

    def cost(self) -> float:
        excess = np.maximum(self.torque_share - TORQUE_SHARE, 0.0)
        return math.log10(self.condition_number) + PENALTY * float(excess @ excess)


def quality(rob: RobotModel, exc: Excitation, base: np.ndarray, samples: int = SAMPLES) -> Quality:
    """The condition number of the stacked regressor over ``samples`` instants of a period, and
    the nominal torques' share of the efforts (base parameters ``base``)."""
    t = np.arange(samples) * exc.period / samples
    q, rates, accelerations = exc.desired(t)
    Y = mapped(rob, "Y", q, rates, rates, accelerations)
    B1 = mapped(rob, "B1", q)
    tau = np.linalg.solve(B1, (Y @ base)[..., None])[..., 0]
    stacked = np.ascontiguousarray(Y.reshape(-1, Y.shape[2]))
    gram = stacked.T @ stacked
    norms = np.sqrt(np.diag(gram))
    norms = np.where(norms > 0, norms, 1.0)
    eigenvalues = np.linalg.eigvalsh(gram / np.outer(norms, norms))      # σ² of the scaled columns
    cond = math.sqrt(eigenvalues[-1] / eigenvalues[0]) if eigenvalues[0] > 0 else math.inf
    return Quality(cond if math.isfinite(cond) else 1e300, np.abs(tau).max(axis=0) / rob.limits.effort)


def optimise(rob: RobotModel, period: float = DEFAULTS["period"], harmonics: int = DEFAULTS["harmonics"],
             iterations: int = DEFAULTS["iterations"], seed: int = DEFAULTS["seed"],
             duration: float = DEFAULTS["duration"], dt: float = DEFAULTS["dt"]) -> tuple[Excitation, Quality]:
    """The excitation of ``rob`` of least cost (module docstring) and its quality."""
    limits = Limits.of(rob)
    base = rob.to_base(rob.standard_defaults())
    nz, joints = rob.dims.quasi_velocities, rob.dims.coordinates - 3
    rng = np.random.default_rng(seed)
    rate_scale = np.r_[BASE_LIMITS["v"], BASE_LIMITS["omega"],
                       np.where(np.isfinite(limits.velocity), limits.velocity, 1.0)] / harmonics
    centre, half = (limits.upper + limits.lower) / 2, (limits.upper - limits.lower) / 2

    def excitation(z: np.ndarray) -> Excitation:
        a = z[:nz * harmonics].reshape(nz, harmonics) * rate_scale[:, None]
        b = z[nz * harmonics:2 * nz * harmonics].reshape(nz, harmonics) * rate_scale[:, None]
        return limits.feasible(Excitation(rob.name, period, a, b, centre + half * z[2 * nz * harmonics:],
                                          duration, dt))

    def cost(z: np.ndarray) -> float:
        return quality(rob, excitation(z), base).cost()

    size = 2 * nz * harmonics + joints
    draws = [rng.normal(scale=0.5, size=size) for _ in range(STARTS)]
    costs = [cost(z) for z in draws]
    best = int(np.argmin(costs))
    z, f, step = draws[best], costs[best], 0.2
    for _ in range(iterations):
        trial = z + step * rng.normal(size=size)
        g = cost(trial)
        if g < f:
            z, f, step = trial, g, step * 1.5
        else:
            step *= 1.5 ** -0.25                        # 1/5 success rule: steady at one success in five
    exc = excitation(z)
    return exc, quality(rob, exc, base)


def excitation_text(exc: Excitation, quality_: Quality, robot_file: Path, out: Path, seed: int,
                    iterations: int) -> str:
    """The excitation file (TOML): the robot file relative to it, the run, the series and how
    good it is."""
    import os

    data = {"kind": KIND, "robot": exc.robot,
            "robot_file": os.path.relpath(Path(robot_file).resolve(), Path(out).resolve().parent),
            "duration": exc.duration, "dt": exc.dt, "period": exc.period,
            "controller": {"natural_frequency": exc.natural_frequency, "damping_ratio": exc.damping_ratio},
            "fourier": {"a": exc.a.tolist(), "b": exc.b.tolist(), "offsets": exc.offsets.tolist()},
            "quality": {"condition_number": quality_.condition_number,
                        "torque_share": quality_.torque_share.tolist(), "samples": SAMPLES,
                        "seed": seed, "iterations": iterations}}
    comment = (f"{HEADER} for {exc.robot}: a finite Fourier series of ζ̇ = [v, ω, joint rates]\n"
               f"(period {exc.period:g} s, {exc.harmonics} harmonics), rows a, b per quasi-velocity, offsets\n"
               "the joints' means; `coopctl drive THIS_FILE --plant model|mujoco` runs it (coopctl.studies.identify).")
    return toml_text(data, comment)


def _array(value: object, shape: tuple[int, ...], source: Path, key: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, key, f"expected numbers of shape {shape}") from None
    if array.shape != shape:
        raise InputError(source, key, f"has shape {array.shape}, expected {shape}")
    if not np.isfinite(array).all():
        raise InputError(source, key, "entries must be finite")
    return array


def _positive(table: Mapping, key: str, source: Path, where: str = "") -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or not math.isfinite(value):
        raise InputError(source, f"{where}{key}", f"expected a positive number, got {value!r}")
    return float(value)


def read_excitation(path: str | Path) -> tuple[Excitation, Path]:
    """An excitation file and the robot file it names (resolved); refusals name the key."""
    source = Path(path)
    try:
        data = tomllib.loads(source.read_text(encoding="utf-8"))
    except OSError as error:
        raise InputError(source, None, f"cannot read: {error.strerror}") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise InputError(source, None, f"not TOML: {error}") from None
    if data.get("kind") != KIND:
        raise InputError(source, "kind", f'not an excitation file (kind must be "{KIND}"; '
                                         "`coopctl excite` writes them)")
    for key in ("robot", "robot_file"):
        if not isinstance(data.get(key), str):
            raise InputError(source, key, "missing or not a string")
    fourier = data.get("fourier")
    if not isinstance(fourier, Mapping):
        raise InputError(source, "fourier", "missing table of a, b, offsets")
    a = np.array(fourier.get("a", []), dtype=object)
    if a.ndim != 2:
        raise InputError(source, "fourier.a", "expected a list of rows, one per quasi-velocity")
    shape = a.shape
    controller = data.get("controller", {})
    if not isinstance(controller, Mapping):
        raise InputError(source, "controller", "expected a table")
    exc = Excitation(robot=data["robot"], period=_positive(data, "period", source),
                     a=_array(fourier["a"], shape, source, "fourier.a"),
                     b=_array(fourier.get("b"), shape, source, "fourier.b"),
                     offsets=_array(fourier.get("offsets"), (shape[0] - 2,), source, "fourier.offsets"),
                     duration=_positive(data, "duration", source), dt=_positive(data, "dt", source),
                     natural_frequency=_positive({**GAINS, **controller}, "natural_frequency", source, "controller."),
                     damping_ratio=_positive({**GAINS, **controller}, "damping_ratio", source, "controller."),
                     robot_file=(source.parent / data["robot_file"]).resolve())
    if abs(exc.steps * exc.dt - exc.duration) > 1e-9 * exc.duration:
        raise InputError(source, "duration", f"{exc.duration:g} s is not a whole number of steps dt = {exc.dt:g} s")
    return exc, exc.robot_file


def check_robot(exc: Excitation, rob: RobotModel, source: Path) -> None:
    """Refuse an excitation whose size or robot is not ``rob``'s."""
    if exc.robot != rob.name:
        raise InputError(source, "robot", f"an excitation of {exc.robot!r}, but its robot file's model is {rob.name!r}")
    if exc.a.shape[0] != rob.dims.quasi_velocities:
        raise InputError(source, "fourier.a", f"{exc.a.shape[0]} rows, but {rob.name} has "
                                              f"{rob.dims.quasi_velocities} quasi-velocities")
