"""An independent dynamics oracle: Pinocchio's rigid-body algorithms on the project's URDF.

Independent of the code under test: Pinocchio (CRBA, RNEA and its derivatives, potential and
kinetic energy, frame Jacobians — C++ spatial algebra, no sympy, no modelgen derivation)
loads the URDF that ``modelgen.robot_file.robot_urdf`` writes, with a planar root joint for the
base (x, y, θ) and the wheels as the URDF's continuous joints. Shared with the code under test
is only the URDF export's tree (placements and axes): the inertials — one random set of
URDF-style ``{mass, com, inertia}`` numbers per sample — are written into Pinocchio's model
directly (``pin.Inertia``) and turned into standard parameters by ``rob.standard_from_inertials``
(the project's parser) for the compiled kernels — with non-zero products of inertia of both
signs, wheel mass and wheel spin inertia.

Pinocchio's velocity is ``v = [v_x, v_y, ω]`` (the planar joint's, in the platform's own axes),
the two wheel rates and θ̇1, θ̇2. The project's q = [x, y, θ, θ1, θ2] has no wheel angles: they
are eliminated by the rolling relation (wheel rates (v ∓ l ω)/r, v = ẋ cos θ + ẏ sin θ, left
wheel at +l), so ``v = S(q) q̇`` with S written out below, and the project's model
is the rolling relation substituted into the bodies' Lagrangian:

    M = Sᵀ M_pin S,  T = T_pin(S q̇),  V = V_pin,  G = Qᵀ g_pin,  B = Sᵀ [e_l e_r e_1 e_2]

(Q: how q moves Pinocchio's configuration, in its tangent space). C is the Christoffel
matrix of that M, built here from Pinocchio's exact derivatives of M_pin (RNEA derivatives);
Pinocchio's own Lagrange–d'Alembert form Sᵀ(M_pin Ṡ + C_pin S) is *not* that matrix off the
constraint manifold (it differs by the rolling constraint's curvature term, tested below),
but after the reduction q̇ = H̄ ζ̇ both are the real constrained dynamics and agree.
"""
from __future__ import annotations


import numpy as np
import pinocchio as pin
import pytest

from conftest import ROBOTS, free_robot_rollout, random_inertials, random_q, relative_error
from pinocchio_oracle import GRAVITY, RollingRobot, christoffel
from modelgen.robot_file import load_robot_file, robot_urdf

N_STATES = 100
TOLERANCE = 1e-12        # observed ≤ 7e-15 (relative to max(1, |entries|))
WHEELS = ("wheel_left_joint", "wheel_right_joint")
JOINTS = ("root_joint", "theta_1", "theta_2", *WHEELS)


def oracle_inertials(rng: np.random.Generator) -> dict[str, dict]:
    """Random physically valid inertials whose products of inertia (about the centre of mass,
    and so generically about the frame origin), wheel mass and wheel spin inertia are all
    clearly non-zero:
    a model that drops or flips any of them fails."""
    while True:
        inertials = random_inertials(rng)
        products = [inertials[b]["inertia"][i][j] for b in ("platform", "link1", "link2")
                    for i, j in ((0, 1), (0, 2), (1, 2))]
        wheel = inertials["wheel"]
        if min(map(abs, products)) > 1e-2 and wheel["mass"] > 0.1 and wheel["inertia"][1][1] > 0.05:
            return inertials


def quasi_velocity_basis(choice: str, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """H̄ = blockdiag(H, I₂) and ∂H̄/∂θ (θ is the only coordinate H̄ depends on): unicycle
    H = [[cos θ, 0], [sin θ, 0], [0, 1]] (η̇ = [v, ω]), paper H = [[cot θ, 0], [1, 0], [0, 1]]
    (η̇ = [ẏ, θ̇])."""
    c, s = np.cos(theta), np.sin(theta)
    H, dH = np.zeros((5, 4)), np.zeros((5, 4))
    H[2, 1] = H[3, 2] = H[4, 3] = 1.0
    if choice == "unicycle":
        H[0, 0], H[1, 0] = c, s
        dH[0, 0], dH[1, 0] = -s, c
    else:                                   # paper: η̇ = [ẏ, θ̇], ẋ = cot θ ẏ
        H[0, 0], H[1, 0] = c / s, 1.0
        dH[0, 0] = -1.0 / s ** 2
    return H, dH


BODY_JOINTS = {"platform": ("root_joint",), "link1": ("theta_1",), "link2": ("theta_2",), "wheel": WHEELS}
"""The joint each body of the two-link robot moves with in Pinocchio (both wheels are the robot
file's one wheel body); each body's frame is its joint's frame (the URDF export's links carry
no offset of their own, and no massive link hangs on a fixed joint)."""


def pinocchio_robot(description, inertials: dict[str, dict]) -> RollingRobot:
    """Pinocchio's model of one robot: the tree (placements, axes) from its URDF export, each
    body's inertia built here from the test's own numbers ``{mass, com, inertia}`` — through
    Pinocchio's ``Inertia``, not through the project's parser or URDF writer, so that an error
    in how the project reads an inertial cannot be shared by the oracle."""
    model = pin.buildModelFromXML(robot_urdf(description), pin.JointModelPlanar())
    for body, joints in BODY_JOINTS.items():
        table = inertials[body]
        for joint in joints:
            model.inertias[model.getJointId(joint)] = pin.Inertia(
                float(table["mass"]), np.array(table["com"], dtype=float), np.array(table["inertia"], dtype=float))
    return RollingRobot(model, ["theta_1", "theta_2"], WHEELS, description.geometry["r"])


@pytest.fixture(scope="module")
def samples(robot):
    """≥ 100 states of each robot, each with its own random inertials and Pinocchio model,
    random wheel angles (the model must not depend on them) and rates."""
    description = load_robot_file(ROBOTS / f"{robot.name}.toml")
    rng = np.random.default_rng(90 if robot.name == "paper" else 91)
    out = []
    for _ in range(N_STATES):
        inertials = oracle_inertials(rng)
        pr = pinocchio_robot(description, inertials)
        q = random_q(robot, rng)
        wheel_angles = rng.uniform(-np.pi, np.pi, 2)
        out.append({"pr": pr, "p": robot.standard_from_inertials(inertials), "q": q,
                    "qdot": rng.normal(size=5), "zeta_dot": rng.normal(size=4),
                    "projected": pr.projected(q, wheel_angles)})
    return out


def test_urdf_loads_as_the_robots_tree(robot, samples):
    """Pinocchio reads the URDF as the robot's tree: planar root, θ1 about z, θ2 and the wheels
    about y; gravity 9.81 along −Z; its potential energy is g Σ m z of the mass centres it
    places (the project's V and G must then agree in sign and size); its gripper frame is at
    the project's forward kinematics. Independent: Pinocchio's forward kinematics."""
    pr = samples[0]["pr"]
    kinds = {name: pr.model.joints[pr.model.getJointId(name)].shortname() for name in JOINTS}
    assert kinds == {"root_joint": "JointModelPlanar", "theta_1": "JointModelRUBZ",
                     "theta_2": "JointModelRUBY", "wheel_left_joint": "JointModelRUBY",
                     "wheel_right_joint": "JointModelRUBY"}
    assert np.array_equal(pr.model.gravity.linear, [0.0, 0.0, -GRAVITY])
    gripper = pr.model.getFrameId("gripper")
    for s in samples:
        pr, qp = s["pr"], s["projected"]["qp"]
        pin.forwardKinematics(pr.model, pr.data, qp)
        pin.updateFramePlacements(pr.model, pr.data)
        heights = sum(pr.model.inertias[j].mass * pr.data.oMi[j].act(pr.model.inertias[j].lever)[2]
                      for j in range(1, pr.model.njoints))
        V = pin.computePotentialEnergy(pr.model, pr.data, qp)
        assert abs(V - GRAVITY * heights) <= 1e-12 * max(1.0, abs(V))
        assert relative_error(robot.potential_energy(s["q"], s["p"])[0], V) < TOLERANCE
        assert relative_error(robot.fk(s["q"])[:3], pr.data.oMf[gripper].translation) < 1e-12


def test_inertia_matrix_energies_gravity_and_inputs(robot, samples):
    """M = Sᵀ M_pin S, T = T_pin(S q̇), V = V_pin, G = Qᵀ g_pin, B = Sᵀ[e_l e_r e_1 e_2] and
    M¹ = H̄ᵀ M H̄, G¹ = H̄ᵀ G, B¹ = H̄ᵀ B (H̄ written out here) to 1e-12, at 100
    states with random inertials. Independent: Pinocchio's CRBA, energies and gravity."""
    for s in samples:
        q, p, qdot, ref, pr = s["q"], s["p"], s["qdot"], s["projected"], s["pr"]
        H, _ = quasi_velocity_basis(robot.quasi_velocities, q[2])
        assert relative_error(robot.M(q, p), ref["M"]) < TOLERANCE
        T_pin = pin.computeKineticEnergy(pr.model, pr.data, ref["qp"], ref["S"] @ qdot)
        assert relative_error(robot.kinetic_energy(q, qdot, p)[0], T_pin) < TOLERANCE
        assert relative_error(robot.potential_energy(q, p)[0],
                              pin.computePotentialEnergy(pr.model, pr.data, ref["qp"])) < TOLERANCE
        assert relative_error(robot.G(q, p), ref["G"]) < TOLERANCE
        assert relative_error(robot.B(q), ref["B"]) < TOLERANCE
        assert relative_error(robot.M1(q, p), H.T @ ref["M"] @ H) < TOLERANCE
        assert relative_error(robot.G1(q, p), H.T @ ref["G"]) < TOLERANCE
        assert relative_error(robot.B1(q), H.T @ ref["B"]) < TOLERANCE


def test_coriolis_matrix_is_the_christoffel_matrix_of_pinocchios_inertia(robot, samples):
    """C(q, q̇) against the Christoffel symbols of M = Sᵀ M_pin S, with ∂M/∂q from Pinocchio's
    RNEA derivatives (exact, no finite differences), at random q̇ off and on the constraint
    manifold. The matrix, not only C q̇: a skew term S(q̇) with S(q̇) q̇ = 0 changes neither
    C q̇ nor the skew-symmetry of Ṁ − 2C, but breaks C(u) w = C(w) u. Independent."""
    for s in samples:
        q, p, ref = s["q"], s["p"], s["projected"]
        H, _ = quasi_velocity_basis(robot.quasi_velocities, q[2])
        for qdot in (s["qdot"], H @ s["zeta_dot"]):
            assert relative_error(robot.C(q, qdot, p), christoffel(ref["dM"], qdot)) < TOLERANCE


def test_reduced_dynamics_are_pinocchios_constrained_dynamics(robot, samples):
    """With v = S̃ ζ̇, S̃ = S H̄ (the motions the constraints allow), the Lagrange–d'Alembert
    equations of Pinocchio's model are S̃ᵀ(M_pin (S̃ ζ̈ + S̃̇ ζ̇) + C_pin S̃ ζ̇ + g_pin) = S̃ᵀ τ_pin:
    M¹ = S̃ᵀ M_pin S̃, C¹ = S̃ᵀ(M_pin S̃̇ + C_pin S̃) (Pinocchio's computeCoriolisMatrix) and
    C¹ ζ̇ = S̃ᵀ(M_pin S̃̇ ζ̇ + Pinocchio's velocity products). Off the manifold the project's
    C q̇ (the rolling relation substituted into the Lagrangian) is d'Alembert's plus the
    rolling constraint's curvature term K = (p_l + p_r)(a' e_θᵀ − e_θ a'ᵀ) q̇, p_w the wheels'
    spin momenta from Pinocchio, a' = ∂(rolling row)/∂θ; H̄ᵀ K = 0 on the manifold, which is
    why the reduced dynamics are exact. Independent."""
    largest_curvature_term = 0.0
    for s in samples:
        q, p, zeta_dot, ref, pr = s["q"], s["p"], s["zeta_dot"], s["projected"], s["pr"]
        H, dH = quasi_velocity_basis(robot.quasi_velocities, q[2])
        S, dS, M_pin, qp = ref["S"], ref["dS"], ref["M_pin"], ref["qp"]
        qdot = H @ zeta_dot
        S_red = S @ H
        S_red_dot = (dS @ H + S @ dH) * qdot[2]
        C_pin = pin.computeCoriolisMatrix(pr.model, pr.data, qp, S_red @ zeta_dot)
        assert relative_error(robot.C1(q, zeta_dot, p),
                              S_red.T @ (M_pin @ S_red_dot + C_pin @ S_red)) < TOLERANCE
        bias = S_red.T @ (M_pin @ S_red_dot @ zeta_dot + pr.velocity_products(qp, S_red @ zeta_dot))
        assert relative_error(robot.C1(q, zeta_dot, p) @ zeta_dot, bias) < TOLERANCE
        assert relative_error(robot.M1(q, p), S_red.T @ M_pin @ S_red) < TOLERANCE

        # off the manifold: substituted Lagrangian = d'Alembert + curvature of rolling
        a_prime, e_theta = np.array([-np.sin(q[2]), np.cos(q[2]), 0, 0, 0]) / pr.radius, np.eye(5)[2]
        for u, on_manifold in ((s["qdot"], False), (qdot, True)):
            v = S @ u
            momenta = (M_pin @ v)[[pr.iv[w] for w in WHEELS]].sum()
            K = momenta * (np.outer(a_prime, e_theta) - np.outer(e_theta, a_prime)) @ u
            dalembert = S.T @ (M_pin @ dS @ u * u[2] + pr.velocity_products(qp, v))
            assert relative_error(robot.C(q, u, p) @ u, dalembert + K) < TOLERANCE
            if on_manifold:
                assert np.abs(H.T @ K).max() < TOLERANCE * max(1.0, np.abs(K).max())
            else:
                largest_curvature_term = max(largest_curvature_term, np.abs(K).max())
    assert largest_curvature_term > 1.0          # d'Alembert alone would not match off it


def test_gripper_jacobian_against_pinocchios_frame_jacobian(robot, samples):
    """J_e = [world linear velocity of the gripper frame; its yaw rate] · S H̄ from Pinocchio's
    frame Jacobian (local-world-aligned), and J̇_e from its time variation. Independent."""
    for s in samples:
        q, zeta_dot, ref, pr = s["q"], s["zeta_dot"], s["projected"], s["pr"]
        H, dH = quasi_velocity_basis(robot.quasi_velocities, q[2])
        S_red = ref["S"] @ H
        v = S_red @ zeta_dot
        S_red_dot = (ref["dS"] @ H + ref["S"] @ dH) * (H @ zeta_dot)[2]
        frame = pr.model.getFrameId("gripper")
        pin.computeJointJacobiansTimeVariation(pr.model, pr.data, ref["qp"], v)
        pin.updateFramePlacements(pr.model, pr.data)
        J = pin.getFrameJacobian(pr.model, pr.data, frame, pin.LOCAL_WORLD_ALIGNED)[[0, 1, 2, 5]]
        J_dot = pin.getFrameJacobianTimeVariation(pr.model, pr.data, frame,
                                                  pin.LOCAL_WORLD_ALIGNED)[[0, 1, 2, 5]]
        assert relative_error(robot.J_e(q), J @ S_red) < TOLERANCE
        assert relative_error(robot.J_e_dot(q, zeta_dot), J_dot @ S_red + J @ S_red_dot) < TOLERANCE


def test_energy_balance_with_pinocchios_energies(robot):
    """d/dt(T + V) = ζ̇ᵀ(u − d¹) for a free robot under random torques and disturbances, with
    T and V from Pinocchio (T_pin(S H̄ ζ̇), V_pin) at the start and end of an RK4 run of the
    project's reduced dynamics: the energy gained equals the work done. Independent of how
    the project derives T and V (its own energy test uses the project's T and V)."""
    description = load_robot_file(ROBOTS / f"{robot.name}.toml")
    rng = np.random.default_rng(92)
    for _ in range(4):
        inertials = oracle_inertials(rng)
        pr, p = pinocchio_robot(description, inertials), robot.standard_from_inertials(inertials)

        def energy(q, zeta_dot):
            qp = pr.configuration(q, np.zeros(2))
            S, _ = pr.velocity_map(q[2])
            H, _ = quasi_velocity_basis(robot.quasi_velocities, q[2])
            return (pin.computeKineticEnergy(pr.model, pr.data, qp, S @ H @ zeta_dot)
                    + pin.computePotentialEnergy(pr.model, pr.data, qp))

        q0 = np.array([*rng.uniform(-1, 1, 2), np.pi / 2 + rng.uniform(-0.3, 0.3),
                       *rng.uniform(-np.pi, np.pi, 2)])
        zeta0 = rng.normal(scale=0.5, size=4)
        a, b, w = rng.normal(size=4), rng.normal(size=4), rng.uniform(1, 5)
        end = free_robot_rollout(robot, p, q0, zeta0, lambda t: a + b * np.sin(w * t),
                                 rng.normal(scale=0.3, size=5), duration=0.3)
        gained, work = energy(end[:5], end[5:9]) - energy(q0, zeta0), end[9]
        assert abs(work) > 1e-3                      # energy did change
        # RK4 at dt = 1e-3 over 0.3 s: observed ≤ 1e-14 of the energy
        assert abs(gained - work) < 1e-11 * max(1.0, abs(work), abs(energy(q0, zeta0)))
