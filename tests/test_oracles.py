"""Oracles that share nothing with the code they check: standard parameters of inertials
worked out by hand, the committed robots' base parameters derived by hand from their robot
files, and a sweep's draws against the distribution its documentation states."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import ROBOTS, generate
from coopctl.model.robot import load_robot

# ---- the inertia parser -------------------------------------------------------------------

BODY = {"mass": 2.0, "com": [0.1, -0.2, 0.3],
        "inertia": {"ixx": 0.5, "iyy": 0.6, "izz": 0.7, "ixy": -0.05, "ixz": 0.02, "iyz": -0.03}}
"""A body with products of inertia of both signs and a centre of mass off every axis."""
BODY_STANDARD = {
    # m, then m c: 2 × (0.1, −0.2, 0.3)
    "m": 2.0, "mx": 0.2, "my": -0.4, "mz": 0.6,
    # I_o = I_c + m (|c|² E − c cᵀ), |c|² = 0.01 + 0.04 + 0.09 = 0.14:
    "Ixx": 0.5 + 2 * (0.14 - 0.01),            # 0.76
    "Iyy": 0.6 + 2 * (0.14 - 0.04),            # 0.80
    "Izz": 0.7 + 2 * (0.14 - 0.09),            # 0.80
    "Ixy": -0.05 - 2 * (0.1 * -0.2),           # −0.05 + 0.04 = −0.01
    "Ixz": 0.02 - 2 * (0.1 * 0.3),             # 0.02 − 0.06 = −0.04
    "Iyz": -0.03 - 2 * (-0.2 * 0.3),           # −0.03 + 0.12 = 0.09
}
"""Its 10 standard parameters about the body frame's origin (MODEL §1), by hand."""


def _as_matrix(table: dict) -> list[list[float]]:
    i = table
    return [[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]]


@pytest.mark.parametrize("form", ["table", "matrix"])
def test_the_robot_file_parser_against_tensors_worked_out_by_hand(tmp_path, form):
    """A robot file whose link 1 is :data:`BODY` (its inertia as URDF's ixx … izz or as a
    3×3 matrix), generated: the model's standard parameters of link 1 are the ones by hand —
    and so are those a scenario's true inertials give through the runtime's parser."""
    inertia = BODY["inertia"] if form == "table" else _as_matrix(BODY["inertia"])
    text = (ROBOTS / "paper.toml").read_text(encoding="utf-8")
    link1 = text[text.index("[link1]"):text.index("[link2]")]
    entry = ("{ " + ", ".join(f"{k} = {v}" for k, v in inertia.items()) + " }") if form == "table" else str(inertia)
    robot_file = tmp_path / "pinned.toml"
    robot_file.write_text(text.replace('name = "paper"', 'name = "pinned"').replace(
        link1, f"[link1]\nmass = {BODY['mass']}\ncom = {BODY['com']}\ninertia = {entry}\n\n"), encoding="utf-8")
    result = generate(robot_file, tmp_path / "pinned")
    assert result.returncode == 0, result.stderr
    rob = load_robot(tmp_path / "pinned")
    values = dict(zip(rob.standard_names, rob.standard_defaults()))
    runtime = dict(zip(rob.standard_names, load_robot("paper").standard_from_inertials(
        {"link1": {**BODY, "inertia": inertia}})))
    for name, expected in BODY_STANDARD.items():
        assert values[f"link1.{name}"] == pytest.approx(expected, abs=1e-14), name
        assert runtime[f"link1.{name}"] == pytest.approx(expected, abs=1e-14), name


# ---- golden base parameters of the committed two-link robots ---------------------------------

def base_parameters_by_hand(p: dict[str, float], l: float, r: float, d: float) -> dict[str, float]:
    """The 14 base parameters of the two-link robot (MODEL §4) from its standard parameters,
    derived by hand: under rolling each wheel spins at (v ± l ω)/r, so its spin moment I_yy
    adds I_yy/r² to the mass along v (two wheels: 2/r²) and (l/r)² I_yy to the moment about the
    vertical (two wheels: 2 l²/r²), its mass 2 m_w l² and its vertical moment 2 I_zz; the arm's
    base, d ahead of the axle, carries both links' masses, adding d (m₁ + m₂) to the platform's
    first moment along x and d² (m₁ + m₂) to its vertical moment. Joint 1 is vertical: of link
    1 only its moment about z and its first moments in the horizontal plane act, and link 2's
    moment about joint 1's axis (its frame's z) groups with it; link 2's first moment along
    its own y (joint 2's axis, parallel to link 1's y) groups onto link 1's; of link 2's
    moments about joint 2 only I_xx − I_zz (the difference the rotation about y changes) and
    the rest of its tensor act."""
    w = 2 * p["wheel.m"]
    masses = p["link1.m"] + p["link2.m"]
    return {
        "beta.platform.m": p["platform.m"] + w + 2 / r**2 * p["wheel.Iyy"] + masses,
        "beta.platform.mx": p["platform.mx"] + d * masses,
        "beta.platform.my": p["platform.my"],
        "beta.platform.Izz": p["platform.Izz"] + l**2 * w + 2 * l**2 / r**2 * p["wheel.Iyy"] + 2 * p["wheel.Izz"]
                             + d**2 * masses,
        "beta.link1.mx": p["link1.mx"],
        "beta.link1.my": p["link1.my"] + p["link2.my"],
        "beta.link1.Izz": p["link1.Izz"] + p["link2.Izz"],
        "beta.link2.mx": p["link2.mx"],
        "beta.link2.mz": p["link2.mz"],
        "beta.link2.Ixx": p["link2.Ixx"] - p["link2.Izz"],
        **{f"beta.link2.{k}": p[f"link2.{k}"] for k in ("Ixy", "Ixz", "Iyy", "Iyz")},
    }


GOLDEN = {
    # paper.toml: platform m = 6, I_zz = 19 about its centre on the origin; wheels massless,
    # no spin moment, I_zz = 6; link 1 m = 1 at (0, 0, 0.5), I_zz = 1 (about the origin: the
    # mass is on the axis, 1); link 2 m = 1 at (0.3, 0, 0), I = diag(0, 1, 1): about its origin
    # I_xx = 0, I_yy = I_zz = 1 + 0.3² = 1.09. l = 1, r = 0.5, d = 0.3.
    "paper": {"beta.platform.m": 6 + 1 + 1,                          # 8
              "beta.platform.mx": 0.3 * 2,                           # 0.6
              "beta.platform.my": 0.0,
              "beta.platform.Izz": 19 + 2 * 6 + 0.09 * 2,            # 31.18
              "beta.link1.mx": 0.0, "beta.link1.my": 0.0,
              "beta.link1.Izz": 1 + 1.09,                            # 2.09
              "beta.link2.mx": 0.3, "beta.link2.mz": 0.0,
              "beta.link2.Ixx": 0 - 1.09,                            # −1.09
              "beta.link2.Ixy": 0.0, "beta.link2.Ixz": 0.0, "beta.link2.Iyy": 1.09, "beta.link2.Iyz": 0.0},
    # tall.toml: platform m = 7 at (−0.05, 0.01, 0.1), I_zz = 7 (|c|² − c_z² = 0.0026: 7.0182 about
    # the origin); wheels m = 0.8, I_yy = 0.07, I_zz = 0.04; link 1 m = 1.5 at (0.01, 0, 0.6),
    # I_zz = 0.03 (+ 1.5 × 0.0001 = 0.03015); link 2 m = 0.8 at (0.4, 0, 0.01), I_xx = 0.002,
    # I_yy = I_zz = 0.045, I_xz = 0.001: about its origin I_xx = 0.002 + 0.8 × 0.0001 = 0.00208,
    # I_yy = 0.045 + 0.8 × 0.1601 = 0.17308, I_zz = 0.045 + 0.8 × 0.16 = 0.173,
    # I_xz = 0.001 − 0.8 × 0.4 × 0.01 = −0.0022. l = 0.8, r = 0.4, d = 0.4.
    "tall": {"beta.platform.m": 7 + 1.6 + 12.5 * 0.07 + 2.3,                     # 11.775
             "beta.platform.mx": -0.35 + 0.4 * 2.3,                             # 0.57
             "beta.platform.my": 0.07,
             "beta.platform.Izz": 7.0182 + 1.28 * 0.8 + 8 * 0.07 + 0.08 + 0.16 * 2.3,   # 9.0502
             "beta.link1.mx": 0.015, "beta.link1.my": 0.0,
             "beta.link1.Izz": 0.03015 + 0.173,                                 # 0.20315
             "beta.link2.mx": 0.32, "beta.link2.mz": 0.008,
             "beta.link2.Ixx": 0.00208 - 0.173,                                 # −0.17092
             "beta.link2.Ixy": 0.0, "beta.link2.Ixz": -0.0022, "beta.link2.Iyy": 0.17308,
             "beta.link2.Iyz": 0.0},
}
"""The base parameters of the committed two-link robots, from their robot files' numbers."""


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_golden_base_parameters_of_the_committed_robots(name):
    rob = load_robot(name)
    base = dict(zip(rob.base_definitions, rob.to_base(rob.standard_defaults())))
    assert base.keys() == GOLDEN[name].keys()
    for key, expected in GOLDEN[name].items():
        assert base[key] == pytest.approx(expected, abs=1e-12), key


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_base_parameters_are_the_combinations_derived_by_hand(name):
    rob = load_robot(name)
    g = rob.geometry
    rng = np.random.default_rng(7)
    for _ in range(20):
        p = rng.normal(size=rob.dims.standard)
        expected = base_parameters_by_hand(dict(zip(rob.standard_names, p)), g["l"], g["r"], g["d"])
        base = dict(zip(rob.base_definitions, rob.to_base(p)))
        for key, value in expected.items():
            assert base[key] == pytest.approx(value, abs=1e-12), key


# ---- golden base parameters of the committed URDF robots --------------------------------------
# From the numbers of their vendor URDFs (example-robot-data, copied here by hand) and robot
# files, never through the project's parsers. A body's standard parameters are about its own
# frame's origin: m c and I_o = I_c + m (|c|² E − c cᵀ). Of the last link, turning about its joint
# axis a (the link frame's z or y), only the moment about a, the difference of the two other
# moments, the products and the first moments across a act; fixed links are merged into the link
# that carries them. The forward acceleration's coefficient of the platform is the mass of
# everything it carries plus, per wheel, its spin moment / r² (a wheel spins at v / r).

UR5_ARM = 3.7 + 8.393 + 2.275 + 1.219 + 1.219 + 0.1879    # shoulder … wrist_3 (URDF <mass>)
TIAGO_LIFTED = (6.93198 + 0.6222 + 0.66123                 # torso_lift_link, head_1, head_2 (locked)
                + 0.2197 + 5 * 0.001                       # xtion_link and its five frames
                + 2.083078 + 1.792499 + 2.27586 + 1.892788 + 1.07424 + 0.28722 + 0.05935   # arm_1 … arm_7
                + 3 * 0.1)                                 # arm_tool, wrist_ft, wrist_ft_tool links
TIAGO_BASE = (28.26649 + 0.25821 + 2 * 1e-6 + 0.01         # base_link, cover, antennas, imu
              + 2 * 1.82362 + 4 * (0.101 + 0.03677)        # wheels; casters (fixed: the model locks them)
              + 14.0136 + 0.01 + 0.0001)                   # torso_fixed, its column, rgbd_laser
ARM_7_C = (0.00011, -0.00034, 0.02405)                     # arm_7_link: m 0.05935, I_c diag(1.4e-5, 1.4e-5, 4e-6)
JAW_C = (-0.00157495, -0.0300244, 0.0192755)               # so101's moving jaw: m 0.012

URDF_GOLDEN = {
    # ur5_base.toml: platform m = 40 with c_x = −0.05; wheels m = 1.5, spin moment I_yy = 0.0075,
    # r = 0.1; the arm mounted at x = 0.2 (its base_link, 4.0 kg, centred there; the shoulder
    # pan axis is vertical through it, so every arm mass adds 0.2 m to the first moment).
    # wrist_3 turns about its y: m = 0.1879 centred on its origin, I = diag(0.0171364731454,
    # 0.0171364731454, 0.033822); armature 0.1 (the robot file's).
    "ur5_base": {"beta.platform.m": 40 + 4.0 + UR5_ARM + 2 * 1.5 + 2 * 0.0075 / 0.1**2,      # 65.4939
                 "beta.platform.mx": 40 * -0.05 + 0.2 * (4.0 + UR5_ARM),                      # 2.19878
                 "beta.wrist_3_link.mx": 0.0, "beta.wrist_3_link.mz": 0.0,
                 "beta.wrist_3_link.Ixx": 0.0171364731454 - 0.033822,                         # I_xx − I_zz
                 "beta.wrist_3_link.Iyy": 0.0171364731454,
                 "beta.wrist_3_joint.Ia": 0.1},
    # tiago.toml: the prismatic torso lift carries head (locked), arm and tool links, grouped on
    # the lift; the rest is the base's, with each wheel's spin moment I_zz = 0.00839239692 (its
    # link's z is the axle, its centre on it) / r², r = 0.0985. The base's forward acceleration's
    # coefficient is the sum of the two. arm_7 turns about its z; the three tool links (0.1 kg
    # each, no inertia) lie on that axis at z = 0.046, 0.05385, 0.066575, so they change none of
    # these: mx = m c_x, my = m c_y, I_zz + m (c_x² + c_y²), (I_xx − I_yy) + m (c_y² − c_x²),
    # −m c_x c_y, −m c_x c_z; armature 0.02 (the robot file's).
    "tiago": {"beta.base_footprint.m": TIAGO_BASE + 2 * 0.00839239692 / 0.0985**2,            # 48.4867
              "beta.torso_lift_link.m": TIAGO_LIFTED,                                           # 18.2051
              "beta.arm_7_link.mx": 0.05935 * ARM_7_C[0], "beta.arm_7_link.my": 0.05935 * ARM_7_C[1],
              "beta.arm_7_link.Izz": 4e-6 + 0.05935 * (ARM_7_C[0]**2 + ARM_7_C[1]**2),
              "beta.arm_7_link.Ixx": 0.05935 * (ARM_7_C[1]**2 - ARM_7_C[0]**2),
              "beta.arm_7_link.Ixy": -0.05935 * ARM_7_C[0] * ARM_7_C[1],
              "beta.arm_7_link.Ixz": -0.05935 * ARM_7_C[0] * ARM_7_C[2],
              "beta.arm_7_joint.Ia": 0.02},
    # so101_base.toml: the gripper joint turns the moving jaw about its z; its URDF inertial
    # m = 0.012 at JAW_C, I_c = [[6.61427e-6, −3.19807e-7, −5.90717e-9], [·, 1.89032e-6,
    # −1.09945e-7], [·, ·, 5.28738e-6]]; armature 0.005 (the robot file's). (Its platform's
    # forward-acceleration parameter is not a total mass: its base set groups the shoulder's
    # products of inertia into it, with coefficients up to ~600, so it is not checked here.)
    "so101_base": {"beta.moving_jaw_so101_v1_link.mx": 0.012 * JAW_C[0],
                   "beta.moving_jaw_so101_v1_link.my": 0.012 * JAW_C[1],
                   "beta.moving_jaw_so101_v1_link.Izz": 5.28738e-06 + 0.012 * (JAW_C[0]**2 + JAW_C[1]**2),
                   "beta.moving_jaw_so101_v1_link.Ixx": 6.61427e-06 - 1.89032e-06 + 0.012 * (JAW_C[1]**2 - JAW_C[0]**2),
                   "beta.moving_jaw_so101_v1_link.Ixy": -3.19807e-07 - 0.012 * JAW_C[0] * JAW_C[1],
                   "beta.moving_jaw_so101_v1_link.Ixz": -5.90717e-09 - 0.012 * JAW_C[0] * JAW_C[2],
                   "beta.moving_jaw_so101_v1_link.Iyz": -1.09945e-07 - 0.012 * JAW_C[1] * JAW_C[2],
                   "beta.gripper.Ia": 0.005},
}
"""Base parameters of the committed URDF robots that can be worked out by hand (a few each)."""


@pytest.mark.parametrize("name", sorted(URDF_GOLDEN))
def test_golden_base_parameters_of_the_committed_urdf_robots(name):
    """To 10⁻⁸ relative: the generator snaps the URDF's angles (π/2 as 1.57079632679) to
    rationals, which moves a first moment of 10⁻⁵ by ~10⁻¹⁴."""
    rob = load_robot(name)
    base = dict(zip(rob.base_definitions, rob.to_base(rob.standard_defaults())))
    for key, expected in URDF_GOLDEN[name].items():
        assert base[key] == pytest.approx(expected, rel=1e-8, abs=1e-15), key


def test_tiagos_forward_acceleration_weighs_the_whole_robot():
    """Base and lift together: every URDF link's mass (the 64.961867 kg its <mass> values sum to),
    and the wheels' spin moments over r²."""
    rob = load_robot("tiago")
    base = dict(zip(rob.base_definitions, rob.to_base(rob.standard_defaults())))
    assert TIAGO_BASE + TIAGO_LIFTED == pytest.approx(64.961867, abs=1e-9)
    assert base["beta.base_footprint.m"] + base["beta.torso_lift_link.m"] == pytest.approx(
        64.961867 + 2 * 0.00839239692 / 0.0985**2, rel=1e-12)


# ---- the sweep's draws -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def paper_setup():
    from coopctl.scenario.scenario_file import load_scenario
    from coopctl.sim.setup import setup

    return setup(load_scenario("paper", {"duration": 0.1, "metrics": {"window": [0.0, 0.1]}}), compile=False)


def factors(paper_setup, seed: int, draws: int, spread: float) -> dict[str, np.ndarray]:
    """Per draw, the factor each perturbed quantity was scaled by: the object's mass and
    inertia, and of each robot's link 1 and link 2 the mass, the centre of mass and the
    inertia about it."""
    from coopctl.studies.sweep import PlantSpec, perturbed_plant

    nominal = paper_setup.scenario.plant
    out: dict[str, list[float]] = {}
    for j in range(draws):
        plant = perturbed_plant(paper_setup, PlantSpec((), spread, seed, j)).plant
        (m, inertia), (m0, inertia0) = plant.object_true.values[0], nominal.object_true.values[0]
        out.setdefault("object mass", []).append(m / m0)
        out.setdefault("object inertia", []).append(inertia / inertia0)
        for i, (robot, reference, rob) in enumerate(zip(plant.robots, nominal.robots, paper_setup.team.robots)):
            drawn, base = rob.inertials(robot.true_parameters), rob.inertials(reference.true_parameters)
            for body, axis, entry in (("link1", 2, (2, 2)), ("link2", 0, (1, 1))):
                out.setdefault(f"robot {i + 1} {body} mass", []).append(drawn[body].mass / base[body].mass)
                out.setdefault(f"robot {i + 1} {body} com", []).append(drawn[body].com[axis] / base[body].com[axis])
                out.setdefault(f"robot {i + 1} {body} inertia", []).append(
                    drawn[body].inertia[entry[0]][entry[1]] / base[body].inertia[entry[0]][entry[1]])
    return {key: np.array(values) for key, values in out.items()}


def test_each_factor_is_uniform_and_independent_of_every_other(paper_setup):
    """The documented draw: each factor 1 + U(−S, S), independently — a Kolmogorov–Smirnov
    distance to the uniform law and pairwise correlations within what 600 independent draws
    give (bounds at about 4 standard errors; the generator is seeded, so this is repeatable)."""
    spread, n = 0.3, 600
    drawn = factors(paper_setup, seed=11, draws=n, spread=spread)
    for key, values in drawn.items():
        assert np.all(np.abs(values - 1) <= spread + 1e-12), key
        u = np.sort((values - (1 - spread)) / (2 * spread))
        ks = np.max(np.maximum(np.arange(1, n + 1) / n - u, u - np.arange(n) / n))
        assert ks < 1.95 / np.sqrt(n), (key, ks)                 # α ≈ 0.001
    keys = sorted(drawn)
    correlations = np.corrcoef(np.array([drawn[k] for k in keys]))
    worst = max((abs(correlations[a, b]), keys[a], keys[b]) for a in range(len(keys)) for b in range(a))
    assert worst[0] < 4 / np.sqrt(n), worst                      # the object's inertia is not its mass's factor


def test_sweeps_of_different_seeds_share_no_plant(paper_setup):
    """Seeds s and s + 1 draw different plants (not the same ones shifted by a draw)."""
    a = factors(paper_setup, seed=5, draws=50, spread=0.3)["object mass"]
    b = factors(paper_setup, seed=6, draws=50, spread=0.3)["object mass"]
    assert len(set(np.round(a, 12)) & set(np.round(b, 12))) == 0
    again = factors(paper_setup, seed=5, draws=50, spread=0.3)["object mass"]
    assert np.array_equal(a, again)                               # and a seed's draws are its own
