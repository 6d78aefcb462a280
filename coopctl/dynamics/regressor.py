"""The regressor of the coupled system over the full coupled parameter set (MODEL §4, §11).

Robot i follows the reference motion ζ̇_ri = L_i ẋ_or + P_i ζ̇_0i (a Slotine–Li reference: the
object's through the chain, and a secondary motion ζ̇_0i in the null space of a redundant
robot, zero for a square one), with ζ̈_ri its derivative along the motion; its sliding
variable is s_i = ζ̇_i − ζ̇_ri (= L_i r for a square robot). The law needs, without forming
𝒴 itself, robot by robot:

    𝒴ϑ = Σ L_iᵀ (Y_i ϑ_k(i) + H̄_iᵀ ϑ_di) + Y_o ϑ_o        (the object-space force)
    Y_i ϑ_k(i) + H̄_iᵀ ϑ_di                                  (a redundant robot's own, for its null space)
    𝒴ᵀ[r; s] = [Σ_{i of k} Y_iᵀ s_i per model k; Y_oᵀ r; H̄_i s_i …]   (the adaptation law)

with Y_i = Y_i(q_i, ζ̇_i, ζ̇_ri, ζ̈_ri). For square robots this is paper (16), (18).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from coopctl.dynamics.chain import CoupledKinematics, GraspedRobot
from coopctl.dynamics.team import Team


@dataclass(frozen=True)
class ReferenceMotion:
    """ζ̇_ri and ζ̈_ri of one robot (module docstring)."""

    velocity: ca.SX
    acceleration: ca.SX


def reference_motion(robot: GraspedRobot, xdot_or: ca.SX, xddot_or: ca.SX,
                     secondary: tuple[ca.SX, ca.SX] | None = None) -> ReferenceMotion:
    """ζ̇_r = L ẋ_or (+ P ζ̇_0), ζ̈_r = L ẍ_or + L̇ ẋ_or (+ Ṗ ζ̇_0 + P ζ̇_0'); ``secondary`` =
    (ζ̇_0, ζ̇_0'), the secondary motion and its rate along the motion (redundant robots)."""
    velocity = ca.mtimes(robot.L, xdot_or)
    acceleration = ca.mtimes(robot.L, xddot_or) + robot.L_dot_times(xdot_or, velocity)
    if robot.redundant and secondary is not None:
        zeta_0, zeta_0_rate = secondary
        velocity = velocity + robot.null(zeta_0)
        acceleration = acceleration + robot.P_dot_times(zeta_0) + robot.null(zeta_0_rate)
    return ReferenceMotion(velocity, acceleration)


def robot_regressor(robot: GraspedRobot, reference: ReferenceMotion) -> ca.SX:
    """Y_i(q_i, ζ̇_i, ζ̇_ri, ζ̈_ri)."""
    return robot.rob.symbolic["Y"](robot.q, robot.zeta_dot, reference.velocity, reference.acceleration)


@dataclass(frozen=True)
class RegressorTerms:
    """Robot i's part of the regressor products (module docstring), for its model's base
    parameters ϑ_k and its bias ϑ_di: Y_theta = L_iᵀ (Y_i ϑ_k + H̄_iᵀ ϑ_di), YT_s = Y_iᵀ s_i,
    H_s = H̄_i s_i; for a redundant robot also the parts of its own law in its null space
    (MODEL §11): null_force = P_iᵀ (Y_i ϑ_k + H̄_iᵀ ϑ_di), null_sliding = P_i s_i, its momentum
    null_momentum = M̂¹_i P_i s_i in the nominal inertia, and null_damping = P_iᵀ M̂¹_i P_i s_i."""

    Y_theta: ca.SX
    YT_s: ca.SX
    H_s: ca.SX
    s: ca.SX | None = None
    null_force: ca.SX | None = None
    null_sliding: ca.SX | None = None
    null_momentum: ca.SX | None = None
    null_damping: ca.SX | None = None


def sliding_variable(robot: GraspedRobot, reference: ReferenceMotion, r: ca.SX) -> ca.SX:
    """s_i = ζ̇_i − ζ̇_ri; L_i r for a square robot (its motion is the object's)."""
    return robot.zeta_dot - reference.velocity if robot.redundant else ca.mtimes(robot.L, r)


def robot_regressor_terms(robot: GraspedRobot, reference: ReferenceMotion, theta: ca.SX, theta_d: ca.SX,
                          r: ca.SX, null_inertia: ca.SX | None = None) -> RegressorTerms:
    """:class:`RegressorTerms` of one robot following ``reference`` while the object's sliding
    variable is ``r``, matrix–vector products only (never 𝒴 itself); ``null_inertia``: a
    redundant robot's nominal M̂¹, the metric of its null-space damping."""
    Y = robot_regressor(robot, reference)
    s = sliding_variable(robot, reference, r)
    force = ca.mtimes(Y, theta) + ca.mtimes(robot.H_bar.T, theta_d)
    null = {}
    if robot.redundant:
        sliding = robot.null(s)
        momentum = ca.mtimes(null_inertia, sliding)
        null = {"null_force": robot.null_force(force), "null_sliding": sliding, "null_momentum": momentum,
                "null_damping": robot.null_force(momentum)}
    return RegressorTerms(Y_theta=ca.mtimes(robot.L.T, force), YT_s=ca.mtimes(Y.T, s),
                          H_s=ca.mtimes(robot.H_bar, s), s=s, **null)


def split_parameters(team: Team, theta: ca.SX, n_object: int) -> tuple[list[ca.SX], ca.SX, list[ca.SX]]:
    """A vector over the full coupled parameter set split into each model's base parameters,
    the object's ``n_object`` parameters and each robot's bias."""
    offsets = team.base_offsets
    n_base = offsets[-1]
    theta_models = [theta[offsets[k]:offsets[k + 1]] for k in range(len(team.models))]
    widths = [rob.dims.coordinates for rob in team.robots]
    starts = np.cumsum([n_base + n_object, *widths])
    return (theta_models, theta[n_base:n_base + n_object],
            [theta[int(a):int(b)] for a, b in zip(starts[:-1], starts[1:])])


def regressor_products(team: Team, terms: Sequence[RegressorTerms], Y_o: ca.SX, theta_o: ca.SX,
                       r: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(𝒴 ϑ, 𝒴ᵀ[r; s]) over the full coupled set from the robots' terms (module docstring)."""
    Y_theta = sum((t.Y_theta for t in terms), ca.mtimes(Y_o, theta_o))
    shared = [ca.SX.zeros(rob.dims.base) for rob in team.models]
    for group, t in zip(team.group, terms):
        shared[group] = shared[group] + t.YT_s
    return Y_theta, ca.vertcat(*shared, ca.mtimes(Y_o.T, r), *(t.H_s for t in terms))


def coupled_regressor(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX,
                      secondary: Sequence[tuple[ca.SX, ca.SX] | None] | None = None) -> ca.SX:
    """𝒴 over the full coupled parameter set (MODEL §4, §11): the object-space rows
    [Σ_{i of model k} L_iᵀ Y_i per model k | Y_o | L_iᵀ H̄_iᵀ …], and for each redundant robot
    the rows P_iᵀ [Y_i in its model's columns | 0 | H̄_iᵀ in its bias columns] of its null space
    (the directions through which its parameters act on its own motion, not the object's)."""
    team, task = kin.team, kin.task
    secondary = secondary if secondary is not None else [None] * kin.m
    Y_o = task.object_regressor(team.robots[0].symbolic, kin.x_o, kin.xdot_o, xdot_or, xddot_or)
    Ys = [robot_regressor(robot, reference_motion(robot, xdot_or, xddot_or, sec))
          for robot, sec in zip(kin.robots, secondary)]
    per_model = [ca.SX.zeros(task.size, rob.dims.base) for rob in team.models]
    for group, robot, Y in zip(team.group, kin.robots, Ys):
        per_model[group] = per_model[group] + ca.mtimes(robot.L.T, Y)
    biases = [ca.mtimes(robot.L.T, robot.H_bar.T) for robot in kin.robots]
    rows = [ca.horzcat(*per_model, Y_o, *biases)]
    for i, (group, robot, Y) in enumerate(zip(team.group, kin.robots, Ys)):
        if robot.redundant:
            blocks = [ca.SX.zeros(robot.P.shape[0], rob.dims.base) for rob in team.models]
            blocks[group] = robot.null_force(Y)
            bias = [ca.SX.zeros(robot.P.shape[0], rob.dims.coordinates) for rob in team.robots]
            bias[i] = robot.null_force(robot.H_bar.T)
            rows.append(ca.horzcat(*blocks, ca.SX.zeros(robot.P.shape[0], Y_o.shape[1]), *bias))
    return ca.vertcat(*rows)


def coupled_regressor_products(kin: CoupledKinematics, xdot_or: ca.SX, xddot_or: ca.SX, theta: ca.SX,
                               r: ca.SX, n_object: int,
                               secondary: Sequence[tuple[ca.SX, ca.SX] | None] | None = None,
                               null_inertias: Sequence[ca.SX | None] | None = None
                               ) -> tuple[ca.SX, ca.SX, list[RegressorTerms]]:
    """(𝒴 ϑ, 𝒴ᵀ[r; s], the robots' terms) over the full coupled set without forming 𝒴
    (:func:`regressor_products`), every robot inlined; ``secondary`` and ``null_inertias``:
    the redundant robots' secondary motions and nominal inertias."""
    team, task = kin.team, kin.task
    secondary = secondary if secondary is not None else [None] * kin.m
    null_inertias = null_inertias if null_inertias is not None else [None] * kin.m
    theta_models, theta_o, theta_d = split_parameters(team, theta, n_object)
    terms = [robot_regressor_terms(robot, reference_motion(robot, xdot_or, xddot_or, sec), theta_models[group], td, r,
                                   M)
             for group, robot, td, sec, M in zip(team.group, kin.robots, theta_d, secondary, null_inertias)]
    Y_o = task.object_regressor(team.robots[0].symbolic, kin.x_o, kin.xdot_o, xdot_or, xddot_or)
    return (*regressor_products(team, terms, Y_o, theta_o, r), terms)
