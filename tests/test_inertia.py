"""M and M¹ are symmetric positive definite (MODEL §7), at random states and inertials."""
import numpy as np

from conftest import N_SAMPLES, random_parameters, random_q


def test_inertia_matrices_are_symmetric_positive_definite(robot):
    rng = np.random.default_rng(1)
    for _ in range(N_SAMPLES):
        q, p = random_q(robot, rng), random_parameters(robot, rng)
        for M in (robot.M(q, p), robot.M1(q, p)):
            assert np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
            assert np.linalg.eigvalsh(M).min() > 1e-9 * np.abs(M).max()


def test_reduced_inertia_is_the_projection_of_the_full_one(robot):
    """M¹ = H̄ᵀ M H̄ (4): the generator may simplify, the result must not change."""
    rng = np.random.default_rng(2)
    for _ in range(N_SAMPLES):
        q, p = random_q(robot, rng), random_parameters(robot, rng)
        Hb = robot.H_bar(q)
        assert np.allclose(robot.M1(q, p), Hb.T @ robot.M(q, p) @ Hb, rtol=1e-12, atol=1e-11)
        assert np.allclose(robot.G1(q, p), Hb.T @ robot.G(q, p), rtol=1e-12, atol=1e-11)
