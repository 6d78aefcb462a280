"""The object model: M_o, C_o, G_o, grasp poses and Jacobians, internal-force basis,
regressor — every object kernel against formulas written out here in numpy, and the
runtime's internal-force basis for other grasp sets (coopctl.dynamics.grasps) against the
construction its docstring documents."""
import casadi as ca
import numpy as np
import pytest

from conftest import N_SAMPLES, derivative, relative_error
from coopctl.dynamics.task import PLANAR4
from coopctl.dynamics.chain import CoupledKinematics
from coopctl.dynamics.team import Team

GRAVITY = 9.81
TRIG = 1e-14
"""Bound for entries with sines and cosines: numpy's and the C library's may differ by a few
ulp (measured ≤ 5e-16 here over 20000 states)."""


def _random_object_state(rng):
    return (np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-np.pi, np.pi, 1)]),
            rng.normal(size=4))


def _random_grasp(rng):
    return np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-np.pi, np.pi, 1)])


def _spec_grasps(l_c1, l_c2):
    return np.array([-l_c1, 0, 0, 0.0]), np.array([l_c2, 0, 0, np.pi])


def _rotation(phi):
    """R̄ = blockdiag(R_z(φ), 1): the object's axes, and yaw."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def grasp_jacobian(x_o, grasp):
    """J_io = ∂[p_o + R_z(φ) a; φ + β_0]/∂x_o, differentiated by hand."""
    c, s = np.cos(x_o[3]), np.sin(x_o[3])
    a_x, a_y = grasp[:2]
    J = np.eye(4)
    J[:2, 3] = [-s * a_x - c * a_y, c * a_x - s * a_y]
    return J


def spec_internal_force_basis(phi, l_c1, l_c2):
    """The internal-force basis of two facing grasps at ∓l_c on the object's long axis, as
    tabled in the model: rows f_1x f_1y f_1z τ_1β f_2x f_2y f_2z τ_2β; columns compression,
    shear, bending moment, vertical shear."""
    c, s = np.cos(phi), np.sin(phi)
    columns = {
        "compression": [c, s, 0, 0] + [-c, -s, 0, 0],
        "shear": [-s, c, 0, l_c1] + [s, -c, 0, l_c2],
        "bending": [0, 0, 0, 1] + [0, 0, 0, -1],
        "vertical shear": [0, 0, 1, 0] + [0, 0, -1, 0],
    }
    return np.array(list(columns.values())).T


def test_every_object_kernel_against_numpy(paper):
    """M_o = diag(m, m, m, I), C_o = 0, G_o = [0, 0, m g, 0] (g = 9.81 along −Z), the grasp pose
    p_o + R_z(φ) a, φ + β_0, J_io and J̇_io differentiated by hand, W = that table entry by
    entry, Y_o = [[ẍ, 0], [ÿ, 0], [z̈ + g, 0], [0, φ̈]] — at 120 random states. Independent:
    the formulas are written here from the model's definitions."""
    obj = paper.object
    rng = np.random.default_rng(20)
    for _ in range(N_SAMPLES):
        x_o, xdot_o = _random_object_state(rng)
        p_o, xddot, grasp = rng.uniform(0.1, 10, 2), rng.normal(size=4), _random_grasp(rng)
        l_c = rng.uniform(0.1, 2.0, 2)
        m, inertia = p_o
        phi, phi_dot = x_o[3], xdot_o[3]
        c, s = np.cos(phi), np.sin(phi)
        a_x, a_y = grasp[:2]
        assert relative_error(obj.M_o(p_o), np.diag([m, m, m, inertia])) < 1e-15
        assert np.array_equal(obj.C_o(xdot_o, p_o), np.zeros((4, 4)))
        assert relative_error(obj.G_o(p_o), [0, 0, m * GRAVITY, 0]) < 1e-15
        pose = np.concatenate([x_o[:3] + _rotation(phi)[:3, :3] @ grasp[:3], [phi + grasp[3]]])
        assert relative_error(obj.grasp_pose(x_o, grasp), pose) < TRIG
        assert relative_error(obj.J_io(x_o, grasp), grasp_jacobian(x_o, grasp)) < TRIG
        J_dot = np.zeros((4, 4))
        J_dot[:2, 3] = phi_dot * np.array([-c * a_x + s * a_y, -s * a_x - c * a_y])
        assert relative_error(obj.J_io_dot(x_o, xdot_o, grasp), J_dot) < TRIG
        assert relative_error(obj.W(x_o, l_c), spec_internal_force_basis(phi, *l_c)) < TRIG
        Y_o = np.array([[xddot[0], 0], [xddot[1], 0], [xddot[2] + GRAVITY, 0], [0, xddot[3]]])
        assert relative_error(obj.Y_o(xddot), Y_o) < 1e-15


def test_grasp_jacobians_are_derivatives_of_the_grasp_pose(paper):
    """J_io ẋ_o = d/dt grasp_pose and J̇_io = d/dt J_io by Richardson-extrapolated finite
    differences of the kernels themselves (an independent route: no formula)."""
    rng = np.random.default_rng(21)
    for _ in range(N_SAMPLES):
        x_o, xdot_o = _random_object_state(rng)
        grasp = _random_grasp(rng)
        J = paper.object.J_io(x_o, grasp)
        # finite differences (O(h⁴) at h = 2e-4, round-off ≈ eps/h): measured ≤ 2e-11
        assert relative_error(J @ xdot_o, derivative(
            lambda x: paper.object.grasp_pose(x, grasp), x_o, xdot_o)) < 1e-10
        assert relative_error(paper.object.J_io_dot(x_o, xdot_o, grasp), derivative(
            lambda x: paper.object.J_io(x, grasp), x_o, xdot_o)) < 1e-10


def test_internal_forces_do_no_work_on_the_object(paper):
    """J_oᵀ W = 0 with the spec's grasps (robot 1 at −l_c1, robot 2 at +l_c2, facing), and
    W has full column rank: four independent internal forces. Independent: J_o by hand."""
    rng = np.random.default_rng(22)
    for _ in range(N_SAMPLES):
        x_o, _ = _random_object_state(rng)
        l_c = rng.uniform(0.1, 2.0, 2)
        J_o = np.vstack([grasp_jacobian(x_o, g) for g in _spec_grasps(*l_c)])
        W = paper.object.W(x_o, l_c)
        assert np.abs(J_o.T @ W).max() < TRIG * max(1.0, *l_c)
        assert np.linalg.svd(W, compute_uv=False)[-1] > 0.5      # orthogonal-ish columns


def test_spec_grasp_jacobian_is_the_papers(paper):
    """J_1oᵀ and J_2oᵀ as printed in the paper's Section 5 (with the spec's sign reading).
    Independent: typed from the paper."""
    rng = np.random.default_rng(23)
    for _ in range(N_SAMPLES):
        x_o, _ = _random_object_state(rng)
        l_c1, l_c2 = rng.uniform(0.1, 2.0, 2)
        g1, g2 = _spec_grasps(l_c1, l_c2)
        s, c = np.sin(x_o[3]), np.cos(x_o[3])
        J1T = np.eye(4)
        J1T[3, :2] = [l_c1 * s, -l_c1 * c]
        J2T = np.eye(4)
        J2T[3, :2] = [-l_c2 * s, l_c2 * c]
        assert relative_error(paper.object.J_io(x_o, g1).T, J1T) < TRIG
        assert relative_error(paper.object.J_io(x_o, g2).T, J2T) < TRIG


def test_object_regressor_identity(paper):
    """M_o ẍ + C_o ẋ + G_o = Y_o(ẍ) [m_o, I_o] between the compiled kernels (the object is
    linear in its parameters), at random ẋ, ẍ and parameters."""
    obj = paper.object
    rng = np.random.default_rng(24)
    for _ in range(N_SAMPLES):
        p_o, xdot, xddot = rng.uniform(0.1, 10, 2), rng.normal(size=4), rng.normal(size=4)
        expected = obj.M_o(p_o) @ xddot + obj.C_o(xdot, p_o) @ xdot + obj.G_o(p_o)
        assert relative_error(obj.Y_o(xddot) @ p_o, expected) < 1e-15


class RuntimeInternalForceBasis:
    """CoupledKinematics.W (coopctl.dynamics.chain, the runtime's) for one grasp set, evaluated
    numerically through a casadi Function of x_o."""

    def __init__(self, rob, grasps):
        m = len(grasps)
        x_o, xdot_o, q = ca.SX.sym("x_o", 4), ca.SX.sym("xdot_o", 4), ca.SX.sym("q", 5 * m)
        kin = CoupledKinematics(Team((rob,) * m), PLANAR4, tuple(grasps), x_o, xdot_o,
                                tuple(q[5 * i:5 * i + 5] for i in range(m)))
        self.function = ca.Function("W", [x_o], [kin.W])

    def __call__(self, x_o):
        return np.array(self.function(x_o))


def documented_internal_force_basis(x_o, grasps):
    """coopctl.dynamics.grasps's documented basis, written out: for each robot i ≥ 2 four columns,
    the wrench R̄ λ robot i applies (force x, y, z and moment about z, in the object's axes)
    balanced by robot 1: rows of robot 1 −J_1o⁻ᵀ J_ioᵀ R̄, rows of robot i R̄, others 0."""
    m = len(grasps)
    R = _rotation(x_o[3])
    J = [grasp_jacobian(x_o, g) for g in grasps]
    W = np.zeros((4 * m, 4 * (m - 1)))
    for i in range(1, m):
        cols = slice(4 * (i - 1), 4 * i)
        W[0:4, cols] = -np.linalg.solve(J[0].T, J[i].T @ R)
        W[4 * i:4 * i + 4, cols] = R
    return W


@pytest.mark.parametrize("m", [2, 3, 4])
def test_runtime_internal_force_basis_for_other_grasp_sets(paper, m):
    """For random grasp sets (off-axis for m = 2, where the two-grasp table does not apply), the
    runtime's W equals the documented construction entry by entry, J_oᵀ W = 0 and W has full
    column rank 4(m − 1). Independent: J_io by hand, numpy."""
    rng = np.random.default_rng(25 + m)
    for _ in range(10):
        grasps = [_random_grasp(rng) for _ in range(m)]
        runtime = RuntimeInternalForceBasis(paper, grasps)
        for _ in range(10):
            x_o, _ = _random_object_state(rng)
            W = runtime(x_o)
            assert W.shape == (4 * m, 4 * (m - 1))
            assert relative_error(W, documented_internal_force_basis(x_o, grasps)) < TRIG
            J_o = np.vstack([grasp_jacobian(x_o, g) for g in grasps])
            assert np.abs(J_o.T @ W).max() < TRIG * max(1.0, np.abs(W).max())
            assert np.linalg.matrix_rank(W) == 4 * (m - 1)


def test_runtime_internal_force_basis_for_the_spec_grasps_is_the_table(paper):
    """Two robots on the object's long axis from either side: the runtime's W is the two-grasp
    table (not the general construction)."""
    rng = np.random.default_rng(29)
    for _ in range(10):
        l_c = rng.uniform(0.1, 2.0, 2)
        runtime = RuntimeInternalForceBasis(paper, _spec_grasps(*l_c))
        for _ in range(10):
            x_o, _ = _random_object_state(rng)
            assert relative_error(runtime(x_o), spec_internal_force_basis(x_o[3], *l_c)) < TRIG


# ---- the spatial object (MODEL §11), against numpy written here ---------------------------
def _quaternion_rotation(quat):
    w, x, y, z = quat / np.linalg.norm(quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rpy(roll, pitch, yaw):
    Rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    Ry = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]])
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _moved(x, nu, h):
    """The pose after h seconds at the constant twist nu (world-frame ω), exactly."""
    angle = np.linalg.norm(nu[3:]) * h
    axis = nu[3:] / np.linalg.norm(nu[3:])
    turn = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    w1, v1, w2, v2 = turn[0], turn[1:], x[3], x[4:]
    quat = np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])
    return np.concatenate([x[:3] + h * nu[:3], quat])


def _spatial_state(rng):
    quat = rng.normal(size=4)
    x = np.concatenate([rng.normal(size=3), quat / np.linalg.norm(quat)])
    A = rng.normal(size=(3, 3))
    inertia = A @ A.T + np.eye(3)
    p_o = np.array([rng.uniform(0.5, 3), inertia[0, 0], inertia[0, 1], inertia[0, 2], inertia[1, 1],
                    inertia[1, 2], inertia[2, 2]])
    return x, rng.normal(size=6), p_o, inertia


def test_spatial_object_kernels_against_numpy(paper):
    """The spatial object of MODEL §11: M_o = blockdiag(m I, R I Rᵀ), C_o ω = ω × I_w ω (Euler's
    equation in world axes) with Ṁ_o − 2 C_o skew (Ṁ_o by central differences along the motion),
    G_o, the grasp frame and its Jacobian (against the frame's motion, differenced), J̇_io, and
    the regressor identity — at random states, quaternions, inertias and grasps."""
    obj = paper.object
    rng = np.random.default_rng(17)
    h = 1e-6
    for _ in range(30):
        x, nu, p_o, inertia = _spatial_state(rng)
        R = _quaternion_rotation(x[3:])
        I_w = R @ inertia @ R.T
        M = obj.object6_M_o(x, p_o)
        assert np.allclose(M, np.block([[p_o[0] * np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), I_w]]),
                           rtol=0, atol=1e-12)
        C = obj.object6_C_o(x, nu, p_o)
        assert np.allclose((C @ nu)[3:], np.cross(nu[3:], I_w @ nu[3:]), rtol=0, atol=1e-12)
        assert np.allclose((C @ nu)[:3], 0, atol=1e-14)
        M_dot = (obj.object6_M_o(_moved(x, nu, h), p_o) - obj.object6_M_o(_moved(x, nu, -h), p_o)) / (2 * h)
        skew = M_dot - 2 * C
        assert np.abs(skew + skew.T).max() < 1e-7 * max(1.0, np.abs(M_dot).max())
        assert np.allclose(obj.object6_G_o(p_o), [0, 0, 9.81 * p_o[0], 0, 0, 0], rtol=0, atol=1e-12)
        grasp = np.concatenate([rng.normal(size=3), rng.uniform(-np.pi, np.pi, 3)])
        T = obj.object6_grasp_pose(x, grasp)
        assert np.allclose(T[:3, :3], R @ _rpy(*grasp[3:]), rtol=0, atol=1e-12)
        assert np.allclose(T[:3, 3], x[:3] + R @ grasp[:3], rtol=0, atol=1e-12)
        J = obj.object6_J_io(x, grasp)
        ahead, behind = (obj.object6_grasp_pose(_moved(x, nu, s * h), grasp) for s in (1, -1))
        velocity = (ahead[:3, 3] - behind[:3, 3]) / (2 * h)
        turning = (ahead[:3, :3] - behind[:3, :3]) / (2 * h) @ T[:3, :3].T        # S(ω_g)
        omega = np.array([turning[2, 1], turning[0, 2], turning[1, 0]])
        assert np.allclose(J @ nu, np.concatenate([velocity, omega]), rtol=0, atol=1e-7)
        J_dot = (obj.object6_J_io(_moved(x, nu, h), grasp) - obj.object6_J_io(_moved(x, nu, -h), grasp)) / (2 * h)
        assert np.allclose(obj.object6_J_io_dot(x, nu, grasp), J_dot, rtol=0, atol=1e-7)
        nu_r, nu_r_dot = rng.normal(size=6), rng.normal(size=6)
        Y = obj.object6_Y_o(x, nu, nu_r, nu_r_dot)
        assert np.allclose(Y @ p_o, M @ nu_r_dot + C @ nu_r + obj.object6_G_o(p_o), rtol=0, atol=1e-11)
