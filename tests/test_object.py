"""The object model (MODEL §2): M_o, G_o, grasp Jacobians, internal-force basis, regressor."""
import numpy as np

from conftest import N_SAMPLES, derivative, relative_error


def _random_object_state(rng):
    return (np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-np.pi, np.pi, 1)]),
            rng.normal(size=4))


def _spec_grasps(l_c1, l_c2):
    return np.array([-l_c1, 0, 0, 0.0]), np.array([l_c2, 0, 0, np.pi])


def test_inertia_and_gravity(paper):
    rng = np.random.default_rng(20)
    for _ in range(N_SAMPLES):
        m, i = rng.uniform(0.1, 10, 2)
        assert np.allclose(paper.object.M_o([m, i]), np.diag([m, m, m, i]), atol=1e-14)
        assert np.allclose(paper.object.G_o([m, i]), [0, 0, m * 9.81, 0], atol=1e-13)
        assert np.abs(paper.object.C_o(rng.normal(size=4), [m, i])).max() == 0.0


def test_grasp_pose_and_jacobians(paper):
    rng = np.random.default_rng(21)
    for _ in range(N_SAMPLES):
        x_o, xdot_o = _random_object_state(rng)
        grasp = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-np.pi, np.pi, 1)])
        pose = paper.object.grasp_pose(x_o, grasp)
        c, s = np.cos(x_o[3]), np.sin(x_o[3])
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        assert np.allclose(pose[:3], x_o[:3] + R @ grasp[:3], atol=1e-13)
        assert np.isclose(pose[3], x_o[3] + grasp[3], atol=1e-14)
        J = paper.object.J_io(x_o, grasp)
        assert relative_error(J @ xdot_o,
                              derivative(lambda x: paper.object.grasp_pose(x, grasp), x_o, xdot_o)) < 1e-9
        assert relative_error(paper.object.J_io_dot(x_o, xdot_o, grasp),
                              derivative(lambda x: paper.object.J_io(x, grasp), x_o, xdot_o)) < 1e-9


def test_internal_forces_do_no_work_on_the_object(paper):
    """J_oᵀ W = 0 with the spec's grasps (robot 1 at −l_c1, robot 2 at +l_c2, facing), and
    W has full column rank: four independent internal forces."""
    rng = np.random.default_rng(22)
    for _ in range(N_SAMPLES):
        x_o, _ = _random_object_state(rng)
        l_c = rng.uniform(0.1, 2.0, 2)
        g1, g2 = _spec_grasps(*l_c)
        J_o = np.vstack([paper.object.J_io(x_o, g1), paper.object.J_io(x_o, g2)])
        W = paper.object.W(x_o, l_c)
        assert np.abs(J_o.T @ W).max() < 1e-13
        assert np.linalg.matrix_rank(W) == 4


def test_spec_grasp_jacobian_is_the_papers(paper):
    """J_1oᵀ and J_2oᵀ as printed in the paper's Section 5 (with the spec's sign reading)."""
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
        assert np.allclose(paper.object.J_io(x_o, g1).T, J1T, atol=1e-14)
        assert np.allclose(paper.object.J_io(x_o, g2).T, J2T, atol=1e-14)


def test_object_regressor_identity(paper):
    rng = np.random.default_rng(24)
    for _ in range(N_SAMPLES):
        p_o, xddot = rng.uniform(0.1, 10, 2), rng.normal(size=4)
        expected = paper.object.M_o(p_o) @ xddot + paper.object.G_o(p_o)
        assert relative_error(paper.object.Y_o(xddot) @ p_o, expected) < 1e-13
