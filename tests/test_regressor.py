"""Regressor identity, minimality and completeness of the base parameters (MODEL §4, §7)."""
import numpy as np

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


def expected_base_parameters(geometry: dict[str, float]) -> dict[str, dict[str, float]]:
    """The base set of this robot class worked out by hand from the robot's tree: the
    platform turns about the vertical only, so of its parameters only m, mx, my, Izz act
    (mz sits at a constant height, the other moments never turn); a wheel is a mass at
    (0, ±l, r) with yaw inertia I_zz and spin inertia I_yy at the rates (v ∓ l ω)/r, i.e.
    2 I_yy/r² more mass and 2 I_yy l²/r² more yaw inertia; link 1 turns about the vertical
    through the mount point (d, 0, 0), so its mass moves with the platform (m, d·m, d²·m)
    and of the rest only mx, my, Izz act; link 2's origin is on that vertical too (its mass
    joins link 1's), its first moment along the pitch axis (my) and its yaw inertia about
    the vertical (Izz) join link 1's, and its inertia acts through Ixx − Izz (the link turns
    between horizontal and vertical), Ixy, Ixz, Iyy, Iyz: 4 + 0 + 3 + 7 = 14 base parameters."""
    l, r, d = geometry["l"], geometry["r"], geometry["d"]
    alone = ("platform.my", "link1.mx", "link2.mx", "link2.mz", "link2.Ixy", "link2.Ixz",
             "link2.Iyy", "link2.Iyz")
    groups = {
        "platform.m": {"platform.m": 1, "wheel.m": 2, "wheel.Iyy": 2 / r**2, "link1.m": 1, "link2.m": 1},
        "platform.mx": {"platform.mx": 1, "link1.m": d, "link2.m": d},
        "platform.Izz": {"platform.Izz": 1, "wheel.m": 2 * l**2, "wheel.Iyy": 2 * l**2 / r**2,
                         "wheel.Izz": 2, "link1.m": d**2, "link2.m": d**2},
        "link1.my": {"link1.my": 1, "link2.my": 1},
        "link1.Izz": {"link1.Izz": 1, "link2.Izz": 1},
        "link2.Ixx": {"link2.Ixx": 1, "link2.Izz": -1},
        **{name: {name: 1} for name in alone},
    }
    order = ("platform.m", "platform.mx", "platform.my", "platform.Izz", "link1.mx", "link1.my",
             "link1.Izz", "link2.mx", "link2.mz", "link2.Ixx", "link2.Ixy", "link2.Ixz",
             "link2.Iyy", "link2.Iyz")
    return {f"beta.{name}": groups[name] for name in order}


def test_base_parameters_are_the_hand_derived_set(robot):
    """Exactly 14 base parameters (33 standard), led by the parameters and grouped with the
    coefficients of :func:`expected_base_parameters` (l, r, d of the robot file), for both
    robot files. Independent: the grouping is worked out by hand from the tree, not by the
    rank-revealing method under test."""
    expected = expected_base_parameters(robot.geometry)
    assert len(robot.standard_names) == 33
    assert robot.base_names == list(expected)
    for name, row in zip(robot.base_names, robot.base_map):
        want = np.array([expected[name].get(p, 0.0) for p in robot.standard_names])
        assert np.abs(row - want).max() < 1e-12, name
