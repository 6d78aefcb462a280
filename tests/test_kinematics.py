"""Forward kinematics, J_e, J̇_e, the constraint and the input matrix (MODEL §1, §7)."""
import numpy as np

from conftest import N_SAMPLES, derivative, random_q, relative_error


def test_gripper_pose_matches_spec_formula(robot):
    g = robot.geometry
    rng = np.random.default_rng(10)
    for _ in range(N_SAMPLES):
        x, y, th, th1, th2 = q = random_q(robot, rng)
        expected = [x + g["d"] * np.cos(th) - 2 * g["l_2"] * np.sin(th2) * np.cos(th + th1),
                    y + g["d"] * np.sin(th) - 2 * g["l_2"] * np.sin(th2) * np.sin(th + th1),
                    2 * g["l_1"] - 2 * g["l_2"] * np.cos(th2),
                    th + th1]
        assert np.allclose(robot.fk(q), expected, rtol=0, atol=1e-13)


def test_J_e_is_the_derivative_of_fk(robot):
    rng = np.random.default_rng(11)
    for _ in range(N_SAMPLES):
        q, zeta_dot = random_q(robot, rng), rng.normal(size=4)
        qdot = robot.H_bar(q) @ zeta_dot
        assert relative_error(robot.J_e(q) @ zeta_dot, derivative(robot.fk, q, qdot)) < 1e-9


def test_J_e_dot_is_the_time_derivative_of_J_e(robot):
    rng = np.random.default_rng(12)
    for _ in range(N_SAMPLES):
        q, zeta_dot = random_q(robot, rng), rng.normal(size=4)
        qdot = robot.H_bar(q) @ zeta_dot
        assert relative_error(robot.J_e_dot(q, zeta_dot), derivative(robot.J_e, q, qdot)) < 1e-9


def test_H_bar_dot_is_the_time_derivative_of_H_bar(robot):
    rng = np.random.default_rng(13)
    for _ in range(N_SAMPLES):
        q, zeta_dot = random_q(robot, rng), rng.normal(size=4)
        qdot = robot.H_bar(q) @ zeta_dot
        assert relative_error(robot.H_bar_dot(q, zeta_dot), derivative(robot.H_bar, q, qdot)) < 1e-9


def test_det_J_e_matches_spec(robot):
    g = robot.geometry
    rng = np.random.default_rng(14)
    for _ in range(N_SAMPLES):
        q = random_q(robot, rng)
        expected = -2 * g["d"] * g["l_2"] * np.sin(q[4])
        if robot.quasi_velocities == "paper":
            expected /= np.sin(q[2])
        assert np.isclose(np.linalg.det(robot.J_e(q)), expected, rtol=1e-10, atol=1e-13)


def test_closed_form_inverse_and_determinant(robot):
    rng = np.random.default_rng(17)
    for _ in range(N_SAMPLES):
        q = random_q(robot, rng)
        if abs(np.sin(q[4])) < 1e-3:
            continue
        J = robot.J_e(q)
        assert relative_error(robot.J_e_inv(q) @ J, np.eye(4)) < 1e-10 * np.linalg.cond(J)
        assert np.isclose(robot.J_e_det(q)[0], np.linalg.det(J), rtol=1e-12, atol=1e-14)


def test_constraint_annihilates_the_allowed_motion(robot):
    rng = np.random.default_rng(15)
    for _ in range(N_SAMPLES):
        q = random_q(robot, rng)
        A = robot.A(q)
        assert np.allclose(A, [[np.sin(q[2]), -np.cos(q[2]), 0, 0, 0]], atol=1e-15)
        assert np.abs(A @ robot.H_bar(q)).max() < 1e-14


def test_input_matrix_matches_spec(robot):
    """B¹ = blockdiag(Hᵀ B_v, I₂), B_v = (1/r)[[cos θ, cos θ], [sin θ, sin θ], [−l, l]]."""
    l, r = robot.geometry["l"], robot.geometry["r"]
    rng = np.random.default_rng(16)
    for _ in range(N_SAMPLES):
        q = random_q(robot, rng)
        c, s = np.cos(q[2]), np.sin(q[2])
        B_v = np.array([[c, c], [s, s], [-l, l]]) / r
        H = robot.H_bar(q)[:3, :2]
        expected = np.zeros((4, 4))
        expected[:2, :2] = H.T @ B_v
        expected[2:, 2:] = np.eye(2)
        assert np.allclose(robot.B1(q), expected, atol=1e-13)
        assert np.allclose(robot.B(q)[:3, :2], B_v, atol=1e-13)
