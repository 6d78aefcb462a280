"""Redundant robots in a team (issue 17, item 1): TIAGo (10 quasi-velocities) and the UR5
platform (8) holding a ``spatial6`` object (6 directions), at random states that close the
chain, with random physically valid inertials. CasADi's evaluator, nothing compiled.

A redundant robot i moves as ζ̇_i = L_i ẋ_o + P_i ν_i (:mod:`coopctl.dynamics.chain`): the
coupled system's velocity is v = (ẋ_o, ν_1 … ν_m), ζ̇_i = T_i v with T_i = [L_i | … P_i …], and
its inertia and Coriolis matrices are the robots' and the object's mapped by T,

    ℳ_v = blockdiag(M_o, 0) + Σ T_iᵀ M¹_i T_i,   𝒞_v = blockdiag(C_o, 0) + Σ T_iᵀ (M¹_i Ṫ_i + C¹_i T_i),

so ℳ̇_v − 2𝒞_v is skew when each Ṁ¹_i − 2C¹_i and Ṁ_o − 2C_o are and Ṫ_i is the derivative of T_i
along the motion. The object-space inertia the plant integrates with (ℳ ẍ_o = … of
:class:`coopctl.dynamics.coupled.ObjectSpaceModel`) is, for a redundant robot, its
operational-space inertia J_ioᵀ Λ_i J_io, Λ_i = (J_ie M¹_i⁻¹ J_ieᵀ)⁻¹: the robot's null space moves
freely, so no object-space 𝒞 alone describes it (the dense ``CoupledDynamics.coriolis_matrix``
is that of square robots). Ṁ is always taken by finite differences along the motion, an
independent route to the time derivative.
"""
from __future__ import annotations

import re
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from conftest import ROBOTS, SCENARIOS, derivative, relative_error, write_scenario
from coopctl.control.law import ControlLaw
from coopctl.control.null_space import secondary_motion
from coopctl.dynamics.base_set import facing_heading, middle_posture
from coopctl.dynamics.chain import CoupledKinematics, GraspedRobot, rate_weights
from coopctl.dynamics.closure import grasp_task_pose, task_configuration
from coopctl.dynamics.coupled import CoupledDynamics
from coopctl.dynamics.regressor import reference_motion, robot_regressor_terms
from coopctl.dynamics.task import SPATIAL6
from coopctl.dynamics.team import Team
from coopctl.model.robot import load_robot
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup

GRASPS = (np.array([-0.6, 0.0, 0.0, 0.0, 0.0, np.pi / 2]), np.array([0.6, 0.0, 0.0, 0.0, 0.0, -np.pi / 2]))
"""The grasps of the shipped ``tiago_pair``: the ends of a 1.2 m box, grippers facing it."""
SAMPLES = 6


def scaled_parameters(rob, rng: np.random.Generator) -> np.ndarray:
    """The robot file's standard parameters with each body (and each joint's armature and
    damping) scaled by its own factor in [0.5, 1.5]: mass, first moments and inertia of a
    body scaled together stay a physical body."""
    p = rob.standard_defaults().copy()
    for body, names in rob.body_parameter_names.items():
        p[[rob.standard_names.index(f"{body}.{name}") for name in names]] *= rng.uniform(0.5, 1.5)
    return p


def object_parameters(rng: np.random.Generator) -> np.ndarray:
    """[m, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] of a random box about its mass centre."""
    m, (a, b, c) = rng.uniform(0.5, 4.0), rng.uniform(0.05, 1.2, 3)
    return np.array([m, m * (b * b + c * c) / 12, 0.0, 0.0, m * (a * a + c * c) / 12, 0.0, m * (a * a + b * b) / 12])


TIAGO_POSTURE = np.array([0.152, 0.628, 0.633, -0.986, 2.029, 1.108, 1.102, -1.685])
"""The shipped ``tiago_pair``'s posture: gripper forward and level at 0.85 m."""


def interior(rob, q: np.ndarray, margin: float = 0.01) -> bool:
    """Whether every joint with limits is inside them by ``margin`` of its range (where the
    null space's joint-limit barrier is finite and moderate)."""
    lower, upper = rob.joint_limits()
    bounded = np.isfinite(lower) & np.isfinite(upper)
    span = (upper - lower)[bounded]
    return bool(np.all(q[3:][bounded] - lower[bounded] > margin * span)
                and np.all(upper[bounded] - q[3:][bounded] > margin * span))


def closed_chain_state(team: Team, rng: np.random.Generator) -> tuple[np.ndarray, list[np.ndarray]]:
    """The object at the height of the first gripper (TIAGo at its shipped posture), a random
    yaw and a tilt of up to 0.15 rad, and each robot's configuration that closes the chain from
    a random posture near its own (TIAGo's shipped one, else the middle of its ranges) and a
    heading near the one facing its grasp; all joints inside their limits."""
    postures = [TIAGO_POSTURE if rob.name == "tiago" else middle_posture(rob) for rob in team.robots]
    height = team.robots[0].gripper_pose(np.concatenate([[0.0, 0.0, 0.0], postures[0]]))[2, 3]
    while True:
        yaw, tilt, axis = rng.uniform(-np.pi, np.pi), rng.uniform(-0.15, 0.15), rng.uniform(-np.pi, np.pi)
        turn = quaternion_product([np.cos(tilt / 2), np.sin(tilt / 2) * np.cos(axis), np.sin(tilt / 2) * np.sin(axis), 0.0],
                                  [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        x_o = np.concatenate([rng.uniform(-2, 2, 2), [height], turn])
        qs = []
        for rob, posture, g in zip(team.robots, postures, GRASPS):
            lower, upper = rob.joint_limits()
            start = np.clip(posture + rng.uniform(-0.2, 0.2, len(posture)), lower, upper)
            target = grasp_task_pose(rob, SPATIAL6, x_o, g)
            heading = facing_heading(rob, SPATIAL6, target, start) + rng.uniform(-0.2, 0.2)
            q, residual = task_configuration(rob, SPATIAL6, target, heading, start, free_heading=True)
            if residual > 1e-10 or not interior(rob, q):
                break
            qs.append(q)
        if len(qs) == team.m:
            return x_o, qs


def quaternion_product(a, b) -> np.ndarray:
    """a ⊗ b of quaternions (w, x, y, z)."""
    (w1, *v1), (w2, *v2) = a, b
    v1, v2 = np.array(v1), np.array(v2)
    return np.array([w1 * w2 - v1 @ v2, *(w1 * v2 + w2 * v1 + np.cross(v1, v2))])


class Chain:
    """A team's closed chain and coupled dynamics at symbolic (x_o, ẋ_o, q_i, ν_i, π_i, p_o,
    u_i) — u_i the generalized force each robot applies besides a gripper wrench — as CasADi
    functions of those arguments, evaluated in Python."""

    def __init__(self, team: Team):
        self.team, robots = team, team.robots
        self.n = [rob.dims.quasi_velocities for rob in robots]
        x_o, xdot_o = ca.SX.sym("x_o", 7), ca.SX.sym("xdot_o", 6)
        qs = [ca.SX.sym(f"q{i}", rob.dims.coordinates) for i, rob in enumerate(robots)]
        nus = [ca.SX.sym(f"nu{i}", n) for i, n in enumerate(self.n)]
        ps = [ca.SX.sym(f"p{i}", rob.dims.standard) for i, rob in enumerate(robots)]
        us = [ca.SX.sym(f"u{i}", n) for i, n in enumerate(self.n)]
        p_o = ca.SX.sym("p_o", 7)
        self.arguments = [x_o, xdot_o, *qs, *nus, *ps, p_o, *us]
        kin = CoupledKinematics(team, SPATIAL6, GRASPS, x_o, xdot_o, tuple(qs), tuple(nus))
        self.kin = kin
        M_o, C_o, _ = SPATIAL6.object_dynamics(robots[0].symbolic, x_o, xdot_o, p_o)
        size = 6 + sum(self.n)
        M_v, C_v = ca.SX.zeros(size, size), ca.SX.zeros(size, size)
        M_v[:6, :6], C_v[:6, :6] = M_o, C_o
        start = 6
        for robot, rob, q, p, n in zip(kin.robots, robots, qs, ps, self.n):
            T, T_dot = ca.SX.zeros(n, size), ca.SX.zeros(n, size)
            T[:, :6], T[:, start:start + n] = robot.L, robot.P
            T_dot[:, :6], T_dot[:, start:start + n] = robot.L_dot, robot.P_dot_times(ca.SX.eye(n))
            M1, C1 = rob.symbolic["M1"](q, p), rob.symbolic["C1"](q, robot.zeta_dot, p)
            M_v += ca.mtimes([T.T, M1, T])
            C_v += ca.mtimes(T.T, ca.mtimes(M1, T_dot) + ca.mtimes(C1, T))
            start += n
        dyn = CoupledDynamics(kin, ps, p_o, [ca.SX.zeros(rob.dims.coordinates) for rob in robots], us)
        xddot_o = dyn.model.object_acceleration(ca.SX.zeros(6))
        terms = [r.terms for r in dyn.robots]
        self.full = self._function("full", M_v, C_v)
        self.rates = self._function("rates", SPATIAL6.pose_rate(x_o, xdot_o), *(r.q_dot for r in kin.robots))
        self.chain = self._function("chain", *(v for r in kin.robots for v in
                                               (r.L, r.L_dot, r.P, r.P_dot_times(ca.SX.eye(r.P.shape[0])), r.zeta_dot)))
        self.model = self._function("model", dyn.inertia, xddot_o,
                                    *(ca.mtimes(t.accel_map, xddot_o) + t.accel_offset for t in terms),
                                    *(ca.mtimes(t.wrench_map, xddot_o) + t.wrench_offset for t in terms))

    def _function(self, name: str, *outputs: ca.SX):
        f = ca.Function(name, self.arguments, list(outputs))

        def evaluate(values: dict) -> list[np.ndarray]:
            out = f(*self.pack(values))
            return [np.array(o) for o in (out if isinstance(out, (list, tuple)) else [out])]
        return evaluate

    def pack(self, v: dict) -> list:
        return [v["x_o"], v["xdot_o"], *v["q"], *v["nu"], *v["p"], v["p_o"], *v["u"]]

    def sample(self, rng: np.random.Generator) -> dict:
        """A random state that closes the chain, random velocities, inertials and forces."""
        x_o, qs = closed_chain_state(self.team, rng)
        return {"x_o": x_o, "xdot_o": rng.normal(size=6), "q": qs, "nu": [rng.normal(size=n) for n in self.n],
                "p": [scaled_parameters(rob, rng) for rob in self.team.robots], "p_o": object_parameters(rng),
                "u": [rng.normal(scale=5.0, size=n) for n in self.n]}

    def along_motion(self, values: dict, function) -> np.ndarray:
        """d/dt of ``function(values)`` (a matrix of the configuration) along the motion of the
        object (its pose rate) and of the robots (q̇_i = H̄_i ζ̇_i), by finite differences."""
        rates = self.rates(values)
        sizes = np.cumsum([7, *(len(q) for q in values["q"])])

        def at(configuration: np.ndarray) -> np.ndarray:
            x_o, *qs = np.split(configuration, sizes[:-1])
            return function(values | {"x_o": x_o, "q": qs})
        return derivative(at, np.concatenate([values["x_o"], *values["q"]]), np.concatenate([r.ravel() for r in rates]))


TEAMS = {"tiago pair": ("tiago", "tiago"), "tiago and ur5_base": ("tiago", "ur5_base")}


@pytest.fixture(scope="module", params=list(TEAMS))
def chain(request) -> Chain:
    return Chain(Team(tuple(load_robot(name) for name in TEAMS[request.param])))


def test_the_robots_are_redundant_in_spatial6(chain):
    assert [n - 6 for n in chain.n] in ([4, 4], [4, 2])


def test_coupled_redundant_system_is_skew_symmetric(chain):
    """xᵀ(ℳ̇_v − 2𝒞_v)x = 0 for the coupled system in (ẋ_o, ν) (module docstring): the chain's
    L̇_i and Ṗ_i, each robot's C¹_i at the velocity the chain gives it and the spatial object's
    C_o, against Ṁ_v by finite differences."""
    rng = np.random.default_rng(170)
    for _ in range(SAMPLES):
        values = chain.sample(rng)
        M_v, C_v = chain.full(values)
        M_dot = chain.along_motion(values, lambda v: chain.full(v)[0])
        N = M_dot - 2 * C_v
        x = rng.normal(size=len(M_v))
        scale = max(1.0, np.abs(M_dot).max(), np.abs(C_v).max())
        # Richardson differences at h = 2e-4: observed ≤ 2e-10 of the terms
        assert np.abs(N + N.T).max() < 1e-8 * scale
        assert abs(x @ N @ x) < 1e-8 * scale * (x @ x)
        assert np.abs(M_dot).max() > 1.0                          # ℳ_v really changes along the motion


def test_chain_rates_are_the_time_derivatives_of_L_and_P(chain):
    """L̇_i and Ṗ_i (the speed-weighted pseudo-inverse's derivatives, in closed form) are the
    derivatives of L_i and P_i along the motion, by finite differences."""
    rng = np.random.default_rng(171)
    m = len(chain.n)
    for _ in range(SAMPLES):
        values = chain.sample(rng)
        out = chain.chain(values)
        for i in range(m):
            L_dot, P_dot = out[5 * i + 1], out[5 * i + 3]
            assert relative_error(chain.along_motion(values, lambda v: chain.chain(v)[5 * i]), L_dot) < 1e-8
            assert relative_error(chain.along_motion(values, lambda v: chain.chain(v)[5 * i + 2]), P_dot) < 1e-8
            assert np.abs(P_dot).max() > 1e-3


def test_each_redundant_robot_and_the_object_are_skew_symmetric(chain):
    """Ṁ¹_i − 2C¹_i at the velocity ζ̇_i = L_i ẋ_o + P_i ν_i the chain gives the robot (the
    robots' own kernels), and Ṁ_o − 2C_o of the spatial object: what the coupled system's
    skew symmetry and the redundant law's Lyapunov argument rest on."""
    rng = np.random.default_rng(172)
    for _ in range(SAMPLES):
        values = chain.sample(rng)
        out = chain.chain(values)
        for i, rob in enumerate(chain.team.robots):
            q, p, zeta_dot = values["q"][i], values["p"][i], out[5 * i + 4].ravel()
            M1_dot = derivative(lambda x: rob.M1(x, p), q, rob.H_bar(q) @ zeta_dot)
            N = M1_dot - 2 * rob.C1(q, zeta_dot, p)
            assert np.abs(N + N.T).max() < 1e-8 * max(1.0, np.abs(M1_dot).max())
        obj, p_o, x_o, xdot_o = chain.team.robots[0].object, values["p_o"], values["x_o"], values["xdot_o"]
        M_o_dot = derivative(lambda x: obj.object6_M_o(x, p_o), x_o, np.array(chain.rates(values)[0]).ravel())
        N = M_o_dot - 2 * obj.object6_C_o(x_o, xdot_o, p_o)
        assert np.abs(N + N.T).max() < 1e-9 * max(1.0, np.abs(M_o_dot).max())
        assert np.abs(M_o_dot).max() > 1e-3


def test_object_space_inertia_is_the_operational_space_inertia(chain):
    """ℳ = M_o + Σ L̄_iᵀ M¹_i L̄_i with L̄_i = M¹_i⁻¹ J_ieᵀ Λ_i J_io the dynamically consistent
    inverse (numpy, from the kernels: J_ie the gripper's Jacobian, J_io the grasp's), symmetric
    positive definite, and smaller than the kinematic Σ L_iᵀ M¹_i L_i + M_o of the chain's
    speed-weighted L_i (the null space gives way)."""
    rng = np.random.default_rng(173)
    obj = chain.team.robots[0].object
    for _ in range(SAMPLES):
        values = chain.sample(rng)
        inertia = chain.model(values)[0]
        out = chain.chain(values)
        expected = obj.object6_M_o(values["x_o"], values["p_o"])
        kinematic = expected.copy()
        for i, (rob, q, p, g) in enumerate(zip(chain.team.robots, values["q"], values["p"], GRASPS)):
            M1, J, J_io = rob.M1(q, p), rob.gripper_jacobian(q), obj.object6_J_io(values["x_o"], g)
            Minv_JT = np.linalg.solve(M1, J.T)
            L_bar = Minv_JT @ np.linalg.solve(J @ Minv_JT, J_io)
            expected = expected + L_bar.T @ M1 @ L_bar
            kinematic = kinematic + out[5 * i].T @ M1 @ out[5 * i]
        assert relative_error(inertia, expected) < 1e-10
        assert np.allclose(inertia, inertia.T, rtol=0, atol=1e-12 * np.abs(inertia).max())
        assert np.linalg.eigvalsh(inertia).min() > 0
        assert np.linalg.eigvalsh(kinematic - inertia).min() > -1e-9 * np.abs(inertia).max()


def test_coupled_model_solves_the_constrained_equations(chain):
    """The object's and the robots' accelerations and the gripper wrenches of the coupled
    model, under generalized forces u_i, solve the constrained equations directly (numpy,
    from the robots' M¹, C¹, F¹, G¹, gripper Jacobians and rates and the object's kernels):

        M¹_i ζ̈_i + C¹_i ζ̇_i + F¹_i ζ̇_i + G¹_i = u_i + J_ieᵀ F_ie,   J_ie ζ̈_i = J_io ẍ_o + J̇_io ẋ_o − J̇_ie ζ̇_i,
        M_o ẍ_o + C_o ẋ_o + G_o = −Σ J_ioᵀ F_ie."""
    rng = np.random.default_rng(174)
    obj, m = chain.team.robots[0].object, len(chain.n)
    for _ in range(SAMPLES):
        values = chain.sample(rng)
        inertia, xddot_o, *rest = chain.model(values)
        zeta_ddots, wrenches = rest[:m], rest[m:]
        out = chain.chain(values)
        x_o, xdot_o, p_o = values["x_o"], values["xdot_o"], values["p_o"]
        n_all = 6 + sum(n + 6 for n in chain.n)
        A, b = np.zeros((n_all, n_all)), np.zeros(n_all)
        A[:6, :6] = obj.object6_M_o(x_o, p_o)
        b[:6] = -obj.object6_C_o(x_o, xdot_o, p_o) @ xdot_o - obj.object6_G_o(p_o)
        row = 6
        for i, (rob, q, p, g, u) in enumerate(zip(chain.team.robots, values["q"], values["p"], GRASPS, values["u"])):
            n, zeta_dot = chain.n[i], out[5 * i + 4].ravel()
            J, J_dot = rob.gripper_jacobian(q), rob.gripper_jacobian_dot(q, zeta_dot)
            J_io, J_io_dot = obj.object6_J_io(x_o, g), obj.object6_J_io_dot(x_o, xdot_o, g)
            assert relative_error(J @ zeta_dot, J_io @ xdot_o) < 1e-10        # the chain's velocity is admissible
            a, f = row, row + n                                   # ζ̈_i, then F_ie
            A[a:a + n, a:a + n], A[a:a + n, f:f + 6] = rob.M1(q, p), -J.T
            b[a:a + n] = u - (rob.C1(q, zeta_dot, p) + rob.F1(p)) @ zeta_dot - rob.G1(q, p)
            A[f:f + 6, a:a + n], A[f:f + 6, :6] = J, -J_io
            b[f:f + 6] = J_io_dot @ xdot_o - J_dot @ zeta_dot
            A[:6, f:f + 6] = J_io.T
            row = f + 6
        solution = np.linalg.solve(A, b)
        assert relative_error(xddot_o.ravel(), solution[:6]) < 1e-8
        row = 6
        for i, n in enumerate(chain.n):
            assert relative_error(zeta_ddots[i].ravel(), solution[row:row + n]) < 1e-8
            assert relative_error(wrenches[i].ravel(), solution[row + n:row + n + 6]) < 1e-8
            row += n + 6


def _gripper_twist(rob, q: np.ndarray, zeta_dot: np.ndarray) -> np.ndarray:
    """The gripper's twist [ṗ; ω] (world axes) for the robot's velocity ζ̇, by finite
    differences of its pose along q̇ = H̄ ζ̇ (not through its Jacobian)."""
    T = rob.gripper_pose(q)
    T_dot = derivative(rob.gripper_pose, q, rob.H_bar(q) @ zeta_dot)
    W = T_dot[:3, :3] @ T[:3, :3].T
    return np.concatenate([T_dot[:3, 3], 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])])


def test_null_space_motion_moves_neither_gripper_nor_object(chain):
    """A redundant robot's velocity P_i ν (any ν, and the law's secondary motion P_i ζ̇_0
    toward a posture and away from the joint limits) turns its wheels and joints but leaves
    its gripper still (its pose by finite differences), so that — the other robots at rest —
    the object stays still too (J_io ẋ_o = gripper twist, J_io invertible)."""
    rng = np.random.default_rng(175)
    obj = chain.team.robots[0].object
    descents = []
    for rob in chain.team.robots:
        q, zeta_dot, posture = (ca.SX.sym(name, size) for name, size in
                                (("q", rob.dims.coordinates), ("zeta_dot", rob.dims.quasi_velocities),
                                 ("posture", rob.dims.coordinates - 3)))
        descents.append(ca.Function("zeta_0", [q, zeta_dot, posture],
                                    [secondary_motion(rob, q, zeta_dot, posture, 1.0, 0.01)[0]]))
    for _ in range(SAMPLES):
        values = chain.sample(rng)
        out = chain.chain(values)
        for i, (rob, q, g) in enumerate(zip(chain.team.robots, values["q"], GRASPS)):
            P, nu = out[5 * i + 2], values["nu"][i]
            secondary = np.array(descents[i](q, nu, away_from(rob, q, rng))).ravel()
            for velocity in (nu, secondary):
                free = _gripper_twist(rob, q, velocity)
                still = _gripper_twist(rob, q, P @ velocity)
                assert np.linalg.norm(free) > 1e-2                              # the motion has teeth
                assert np.linalg.norm(rob.H_bar(q) @ (P @ velocity)) > 1e-2 * np.linalg.norm(velocity)
                assert np.linalg.norm(still) < 1e-8 * np.linalg.norm(free)
                xdot_o = np.linalg.solve(obj.object6_J_io(values["x_o"], g), still)
                assert np.linalg.norm(xdot_o) < 1e-8 * np.linalg.norm(free)
            J = rob.gripper_jacobian(q)
            assert np.abs(J @ P).max() < 1e-12 * max(1.0, np.abs(J).max())


def away_from(rob, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A preferred posture near the robot's joints q[3:] but not at them, inside the limits."""
    lower, upper = rob.joint_limits()
    return np.clip(q[3:] + rng.normal(scale=0.3, size=len(q) - 3), lower, upper)


def test_null_space_torque_does_no_work_on_the_object(chain):
    """The law's null-space torque u_ni = P_iᵀ(Y_i ϑ̂ + H̄_iᵀ ϑ̂_di − K_n M̂¹_i P_i s_i) does no work
    on any motion of the chain that carries the object: L_iᵀ u_ni = 0 (L_i = J_ie⁺ J_io with the
    speed-weighted J_ie⁺ = V J_ieᵀ(J_ie V J_ieᵀ)⁻¹, V = diag(v_max²), in numpy), so the object
    force Lᵀ U_a of (16) is −K_p r + 𝒴ϑ̂ whatever the null space does. (It is not dynamically
    consistent: on the plant u_ni also accelerates the gripper, through J_ie M¹_i⁻¹ u_ni;
    the Lyapunov function of the whole team accounts for that,
    :func:`test_lyapunov_function_of_a_redundant_team_never_increases`.)"""
    rng = np.random.default_rng(176)
    obj, kin = chain.team.robots[0].object, chain.kin
    xdot_or, xddot_or, r = (ca.SX.sym(name, 6) for name in ("xdot_or", "xddot_or", "r"))
    K_n = ca.SX.sym("K_n")
    functions = []
    for i, (robot, rob) in enumerate(zip(kin.robots, chain.team.robots)):
        theta, theta_d = ca.SX.sym("theta", rob.dims.base), ca.SX.sym("theta_d", rob.dims.coordinates)
        bar, p_hat = ca.SX.sym("bar", rob.dims.coordinates - 3), ca.SX.sym("p_hat", rob.dims.standard)
        secondary = secondary_motion(rob, robot.q, robot.zeta_dot, bar, 1.0, 0.01)
        terms = robot_regressor_terms(robot, reference_motion(robot, xdot_or, xddot_or, secondary), theta, theta_d,
                                      r, rob.symbolic["M1"](robot.q, p_hat))
        functions.append(ca.Function(f"u_n{i}", [*chain.arguments, xdot_or, xddot_or, r, theta, theta_d, bar, p_hat,
                                                 K_n], [ControlLaw.null_torque(terms, K_n)]))
    for _ in range(SAMPLES):
        values = chain.sample(rng)
        motion = [rng.normal(size=6) for _ in range(3)]
        for i, (rob, q, g) in enumerate(zip(chain.team.robots, values["q"], GRASPS)):
            u_n = np.array(functions[i](*chain.pack(values), *motion, rng.normal(size=rob.dims.base),
                                        rng.normal(size=rob.dims.coordinates), away_from(rob, q, rng),
                                        scaled_parameters(rob, rng), 10.0)).ravel()
            J, V = rob.gripper_jacobian(q), np.diag(rate_weights(rob))
            L = V @ J.T @ np.linalg.solve(J @ V @ J.T, obj.object6_J_io(values["x_o"], g))
            assert np.linalg.norm(u_n) > 1e-3
            assert np.abs(L.T @ u_n).max() < 1e-11 * np.linalg.norm(u_n) * max(1.0, np.abs(L).max())


def _exact_tiago_pair(tmp_path, duration: float):
    """``tiago_pair`` on the continuous model plant, exactly parametrised: the nominal robots
    the true ones (no [nominal_inertials]), no disturbances, no start from rest; only the object's nominal mass
    and inertia (2.6 kg against 2 kg) are off, for the adaptation to estimate. A scenario
    file cannot ask for the continuous plant of a URDF robot (its efforts are finite and the
    ``effort`` key takes finite numbers only), so the efforts are lifted through the API."""
    text = (SCENARIOS / "tiago_pair.toml").read_text().replace(
        'robot_file = "../../../modelgen/robots/tiago.toml"', f'robot_file = "{ROBOTS / "tiago.toml"}"')
    head, _, rest = text.partition("[nominal_inertials]")
    text = head + "[[robot]]" + rest.partition("[[robot]]")[2]
    text = re.sub(r"(?m)^disturbance = .*$", "", text).replace("duration = 10.0", f"duration = {duration!r}")
    # at the path's speed from t = 0: the null spaces move at once (the start from rest would ease them in)
    text = text.replace("start = 1.0", "start = 0.0")
    sc = load_scenario(write_scenario(tmp_path, text, "tiago_exact"))
    unlimited = tuple(replace(r, effort=np.full(11, np.inf)) for r in sc.plant.robots)
    return sc.with_changes(plant=sc.plant.with_changes(robots=unlimited))


def test_lyapunov_function_of_a_redundant_team_never_increases(tmp_path):
    """Along 0.2 s of two TIAGos carrying the spatial6 box (continuous model plant, RK4 at the
    scenario's 1 ms, evaluated without compiling), V = ½ Σ s_iᵀ M¹_i s_i + ½ rᵀ M_o r + ½ ϑ̃ᵀΓ⁻¹ϑ̃
    (s_i = ζ̇_i − ζ̇_ri the robots' sliding variables, the recorded ``rMr``) never increases,
    and V(t) + ∫₀ᵗ (rᵀK_p r + K_n (P s)ᵀM̂¹(P s) + sᵀF¹s) = V(0) (the recorded dissipation); the
    null spaces move (toward the posture, damped) while the chain stays closed."""
    sc = _exact_tiago_pair(tmp_path, 0.2)
    prepared = setup(sc, compile=False)
    assert prepared.held is None                                       # the continuous model plant
    structure, P = prepared.structure, prepared.parameters
    step, outputs = structure.step_function(), structure.outputs_function
    theta = structure.theta_true(sc.plant)
    assert np.abs(prepared.theta_hat0 - theta).max() > 0.1            # the object's estimate is off
    rob = prepared.team.robots[0]
    pose, twist, q, nu = ca.SX.sym("x_o", 7), ca.SX.sym("xdot_o", 6), ca.SX.sym("q", 11), ca.SX.sym("nu", 10)
    grasp = ca.SX.sym("grasp", 6)
    null_speed = ca.Function("null_speed", [pose, twist, q, nu, grasp],
                             [ca.norm_2(GraspedRobot.at(rob, SPATIAL6, q, pose, twist, grasp, nu).null(nu))])
    s, V, dissipation, closure, speeds = prepared.initial_state, [], [], [], []
    for k in range(sc.steps + 1):
        t = k * sc.dt
        u = sc.plant.object_true.at(np.array([t]))[0]
        y = structure.output_layout.unpack(np.array(outputs(t, s, u, P)).T)
        state = structure.state_layout.unpack(s[None])
        error = state["theta_hat"][0] - theta
        V.append(0.5 * y["rMr"][0, 0] + 0.5 * error @ error / sc.controller.gains.Gamma)
        dissipation.append(state["dissipation"][0, 0])
        closure.append(y["closure_residual"][0, 0])
        speeds += [float(null_speed(state["x_o"][0], state["xdot_o"][0], state["q"][0][i], state["zeta_dot"][0][i],
                                    GRASPS[i])) for i in range(2)]
        if k < sc.steps:
            s = np.array(step(s, t, u, P)).ravel()
    V, dissipation = np.array(V), np.array(dissipation)
    assert dissipation[-1] > 0.2 * V[0]                                # V really changed
    assert np.diff(V).max() < 0
    # RK4 at 1 ms: observed 1.5e-7 of the dissipation (1e-8 at 0.5 ms)
    assert np.abs(V + dissipation - V[0]).max() < 1e-6 * dissipation[-1]
    assert max(speeds) > 0.1 and max(closure) < 1e-9
    assert np.abs(state["theta_hat"][0] - prepared.theta_hat0).max() > 0     # it adapted
