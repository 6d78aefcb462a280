"""Ṁ − 2C and Ṁ¹ − 2C¹ are skew-symmetric (MODEL §1, §7), with Ṁ from finite differences
of the compiled M along the motion (an independent route to the time derivative)."""
import numpy as np

from conftest import N_SAMPLES, derivative, random_parameters, random_q


def _skew_defect(M_dot: np.ndarray, C: np.ndarray) -> float:
    """max |N + Nᵀ| for N = Ṁ − 2C, relative to the size of the terms."""
    N = M_dot - 2 * C
    return float(np.abs(N + N.T).max() / max(1.0, np.abs(M_dot).max(), np.abs(C).max()))


def test_full_model(robot):
    rng = np.random.default_rng(3)
    for _ in range(N_SAMPLES):
        q, p = random_q(robot, rng), random_parameters(robot, rng)
        qdot = rng.normal(size=5)
        M_dot = derivative(lambda x: robot.M(x, p), q, qdot)
        assert _skew_defect(M_dot, robot.C(q, qdot, p)) < 1e-9


def test_reduced_model(robot):
    rng = np.random.default_rng(4)
    for _ in range(N_SAMPLES):
        q, p = random_q(robot, rng), random_parameters(robot, rng)
        zeta_dot = rng.normal(size=4)
        qdot = robot.H_bar(q) @ zeta_dot
        M1_dot = derivative(lambda x: robot.M1(x, p), q, qdot)
        assert _skew_defect(M1_dot, robot.C1(q, zeta_dot, p)) < 1e-9


def test_coriolis_is_linear_in_velocity_and_matches_christoffel_quadratic_form(robot):
    """C(q, q̇) q̇ = Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q: the Coriolis/centrifugal force itself."""
    rng = np.random.default_rng(5)
    for _ in range(N_SAMPLES // 4):
        q, p = random_q(robot, rng), random_parameters(robot, rng)
        qdot = rng.normal(size=5)
        M_dot = derivative(lambda x: robot.M(x, p), q, qdot)
        grad = np.array([derivative(lambda x: np.array([qdot @ robot.M(x, p) @ qdot]), q, e)[0]
                         for e in np.eye(5)])
        expected = M_dot @ qdot - 0.5 * grad
        got = robot.C(q, qdot, p) @ qdot
        assert np.allclose(got, expected, rtol=1e-8, atol=1e-8 * max(1.0, np.abs(expected).max()))
