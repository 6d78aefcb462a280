"""Regressor identity, minimality and completeness of the base parameters (MODEL §4, §7)."""
import numpy as np
import pytest

from conftest import N_SAMPLES, random_parameters, random_q, relative_error


def _random_arguments(robot, rng):
    return random_q(robot, rng), *(rng.normal(size=4) for _ in range(3))


def test_regressor_identity(robot):
    rng = np.random.default_rng(6)
    for _ in range(N_SAMPLES):
        q, zd, zr, zrr = _random_arguments(robot, rng)
        p = random_parameters(robot, rng)
        expected = robot.M1(q, p) @ zrr + robot.C1(q, zd, p) @ zr + robot.G1(q, p)
        assert relative_error(robot.Y(q, zd, zr, zrr) @ robot.to_base(p), expected) < 1e-9
        assert relative_error(robot.Y_standard(q, zd, zr, zrr) @ p, expected) < 1e-9


def test_base_parameters_are_minimal(robot):
    """Y has full column rank over random states: no base parameter is redundant."""
    rng = np.random.default_rng(7)
    stacked = np.vstack([robot.Y(*_random_arguments(robot, rng)) for _ in range(N_SAMPLES)])
    singular = np.linalg.svd(stacked / np.linalg.norm(stacked, axis=0), compute_uv=False)
    assert stacked.shape[1] == len(robot.base_names)
    assert singular[-1] / singular[0] > 1e-6


def test_base_parameters_are_complete(robot):
    """The standard → base map loses nothing that acts: standard parameters with the same
    base parameters give the same M¹, C¹, G¹."""
    rng = np.random.default_rng(8)
    for _ in range(N_SAMPLES):
        q, zd = random_q(robot, rng), rng.normal(size=4)
        p = random_parameters(robot, rng)
        p_equiv = robot.from_base(robot.to_base(p))
        assert relative_error(robot.M1(q, p_equiv), robot.M1(q, p)) < 1e-11
        assert relative_error(robot.C1(q, zd, p_equiv), robot.C1(q, zd, p)) < 1e-11
        assert relative_error(robot.G1(q, p_equiv), robot.G1(q, p)) < 1e-11
        # and the map is linear and matches its manifest matrix
        assert np.allclose(robot.to_base(p), robot.base_map @ p, rtol=1e-13, atol=1e-13)


def test_paper_base_set_groups_what_the_spec_says(paper):
    """MODEL §4: the platform's yaw inertia, the wheels' (2 I_zw + 2 m_w l² + 2 I_yw l²/r²,
    the spin through the rolling relation) and the arm masses at the mount point (m d²)
    act only through one sum; link 1's and link 2's yaw inertias only through a sum and a
    difference of link 2's moments (the link turns between horizontal and vertical)."""
    g = paper.geometry
    row = dict(zip(paper.standard_names, paper.base_map[paper.base_names.index("beta.platform.Izz")]))
    expected = {"platform.Izz": 1.0, "wheel.Izz": 2.0, "wheel.m": 2 * g["l"] ** 2,
                "wheel.Iyy": 2 * g["l"] ** 2 / g["r"] ** 2,
                "link1.m": g["d"] ** 2, "link2.m": g["d"] ** 2}
    assert {k: v for k, v in row.items() if v} == pytest.approx(expected)
    arm = dict(zip(paper.standard_names, paper.base_map[paper.base_names.index("beta.link1.Izz")]))
    assert {k: v for k, v in arm.items() if v} == {"link1.Izz": 1.0, "link2.Izz": 1.0}
    assert 12 <= len(paper.base_names) <= 16
