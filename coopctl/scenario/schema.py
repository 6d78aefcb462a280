"""Every key of a scenario file, declared once (MODEL §5, §6): what
:mod:`coopctl.scenario.scenario_file` validates against, and what
``python -m coopctl.scenario.schema`` renders as ``docs/reference/scenario-keys.md``.
"""
from __future__ import annotations

from coopctl.control.description import ForceLaw, Redundancy
from coopctl.control.desired_motion import families
from coopctl.model_format.limits import MAX_COND_J_E
from coopctl.sim.description import WHEEL_FRICTION
from coopctl.scenario.keys import (BODIES, BOOLEAN, CHOICE, GAIN, NON_NEGATIVE, NUMBER, NUMBER_OR_NUMBERS,
                                   NUMBERS, PATH, PATHS, POSITIVE, STRING, TABLE, TABLES, Derived, Key, Table,
                                   Variants, markdown, value_text)

MIN_DT = 1e-6
"""The shortest step [s]: nothing in this model needs a finer one."""
MAX_FORCE_GAIN = 1e8
"""The force loop e_I = (I + K_f)⁻¹(λ_I⁰ + F) is solved in the compiled code; beyond this
gain (or this condition number of I + K_f) it no longer holds the digits λ_I needs."""
N_LAMBDA = "n_λ"
"""The size of the internal force, n_o (m − 1) for m robots."""
N_O = "n_o"
"""The size of the object's task space: 4 (planar4), 6 (spatial6)."""

NAME = Key("name", STRING, "names the results folder, `results/<name>/`: `[a-z][a-z0-9_]*`, at most 64 "
                           "characters", Derived("the file's name"))

_PARAMETERS = {
    # family parameter: (unit, meaning) — the defaults are the family's own
    "speed": ("m/s", "v: the speed along the path"),
    "heading_amplitude": ("rad", "a: the amplitude of the path's heading a sin ωt + ψ"),
    "heading_offset": ("rad", "ψ: the path's mean heading"),
    "yaw_amplitude": ("rad/s", "b: the amplitude of the yaw rate b cos ωt"),
    "frequency": ("rad/s", "ω"),
    "velocity": ("m/s, rad/s", "ẋ_od, constant"),
    "amplitude": ("m, rad", "A: x_od = x0 + A ∘ (sin(ωt + ϕ) − sin ϕ)"),
    "phase": ("rad", "ϕ, per coordinate"),
}


def _parameter(name: str, default: object) -> Key:
    unit, meaning = _PARAMETERS[name]
    if isinstance(default, list):
        return Key(name, NUMBERS, meaning, default, unit, shape=str(len(default)))
    return Key(name, NUMBER, meaning, default, unit)


TILT = Table((
    Key("offset", NUMBER, "ϑ_t: the tilt about the object's long axis, offset + amplitude sin(ωt + ϕ)", 0.0,
        "rad"),
    Key("amplitude", NUMBER, "its amplitude (0: held)", 0.0, "rad"),
    Key("frequency", NUMBER, "ω", 0.0, "rad/s"),
    Key("phase", NUMBER, "ϕ", 0.0, "rad"),
))

DESIRED = Table((
    Key("type", CHOICE, "the family of the desired object motion (`coopctl.control.desired_motion`)",
        options=tuple(families())),
    Key("x0", NUMBERS, "x_od(0) = [x, y, z, φ] of the object", unit="m, m, m, rad", shape="4"),
    Key("tilt", TABLE, "a spatial6 object's desired tilt R_d = R_z(φ_d) R_x(ϑ_t) (MODEL §11)", {}, table=TILT),
    Key("start", NUMBER, "τ of a start from rest: the family's motion on the clock σ̇ = 1 − exp(−(t/τ)²), "
                         "from rest with zero acceleration, 99 % of its speed by 2.1 τ; 0: the family's "
                         "motion from t = 0 (`coopctl.control.desired_motion`)", 0.0, "s", range=NON_NEGATIVE),
), Variants("type", {family: tuple(_parameter(name, default) for name, default in parameters.items())
                     for family, parameters in families().items()}))

INITIAL = Table((
    Key("x_o", NUMBERS, "the object's initial pose: [x, y, z, φ], or [x, y, z; quaternion w, x, y, z] "
                        "(spatial6)", Derived("the desired pose at t = 0"), "m, rad", shape="4 or 7"),
    Key("xdot_o", NUMBERS, "the object's initial velocity: ẋ_o, or the twist [ṗ; ω] (spatial6)",
        Derived("0 each"), "m/s, rad/s", shape="4 or 6"),
))

SCHEDULE = Table((
    Key("period", NUMBER, "the time between switches; a multiple of dt", unit="s", range=POSITIVE),
    Key("mass", NUMBERS, "the true masses m_o, in turn", unit="kg", range=NON_NEGATIVE),
    Key("inertia", NUMBERS, "the true inertias I_o, in turn (as many as masses)", unit="kg m²",
        range=NON_NEGATIVE),
))

INERTIA = ("the inertia about the mass centre: I_zz about the vertical (planar4), or the 3 principal "
           "moments or the 6 entries [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] in the object's axes (spatial6)")
OBJECT = Table((
    Key("task", CHOICE, "the object's task space: x, y, z and yaw, held level (the paper's), or position "
                        "and orientation on SO(3) with rigid six-direction grasps (MODEL §11)",
        Derived('"planar4" for the paper\'s robots, "spatial6" for robots from URDF'),
        options=("planar4", "spatial6")),
    Key("mass", NUMBER, "the true mass m_o", unit="kg", range=NON_NEGATIVE, required="unless schedule"),
    Key("inertia", NUMBER_OR_NUMBERS, f"the true {INERTIA}", unit="kg m²", range=NON_NEGATIVE,
        required="unless schedule"),
    Key("nominal_mass", NUMBER, "the controller's nominal m_o", unit="kg", range=NON_NEGATIVE),
    Key("nominal_inertia", NUMBER_OR_NUMBERS, f"the controller's nominal {INERTIA}", unit="kg m²",
        range=NON_NEGATIVE),
    Key("schedule", TABLE, "instead of mass and inertia: true values cycling from t = 0 (planar4)", None,
        table=SCHEDULE),
))

DISTURBANCE = Table((
    Key("bias", NUMBERS, "d = bias + amplitude ∘ sin(ωt + ϕ), on the robot's q coordinates",
        Derived("0 each"), "N, N m", shape="n"),
    Key("amplitude", NUMBERS, "the amplitude of the sine", Derived("0 each"), "N, N m", shape="n"),
    Key("frequency", NUMBER, "ω", 1.0, "rad/s"),
    Key("phase", NUMBER, "ϕ", 0.0, "rad"),
))

ROBOT = Table((
    Key("robot_file", PATH, "this robot's own robot file (a team of different robots)",
        Derived("the scenario's `robot_file`")),
    Key("grasp", NUMBERS, "[a_x, a_y, a_z, β_0]: the grasp point in the object frame and the gripper's "
                          "yaw relative to the object; spatial6: [a_x, a_y, a_z, roll, pitch, yaw], the "
                          "gripper frame's orientation in the object frame as URDF's rpy",
        unit="m, m, m, rad…", shape="4 or 6"),
    Key("heading", NUMBER, "θ_i(0); x_i, y_i and the arm follow from the grasp (MODEL §3)", unit="rad",
        required="unless q0"),
    Key("pitch", NUMBER, "θ_i2(0) of a paper robot, when it must be that",
        Derived("the closure's, found from the arm horizontal (3π/2)"), "rad"),
    Key("posture", NUMBERS, "the joints' preferred values q̄ (q[3:]): where the closure's inverse kinematics "
                            "starts and what a redundant robot's null space tends to (MODEL §11)",
        Derived("the middle of each joint's range (0 where it has none); the null space keeps the "
                "initial joints"), "m, rad", shape="n − 3"),
    Key("effort", NUMBERS, "the robot's torque limits, wheels first (over the robot file's URDF efforts; "
        "inf: none); finite limits make the model plant the held loop, sampled at dt (MODEL §11)",
        Derived("the URDF's efforts; none for a TOML robot"), "N m, N", range=POSITIVE, shape="n_ζ"),
    Key("q0", NUMBERS, "instead of heading and pitch: the whole initial configuration, checked to "
                       "close the chain", None, "m, rad", shape="n"),
    Key("disturbance", TABLE, "the disturbance d_i(t) on the robot", {}, table=DISTURBANCE),
    Key("true_inertials", BODIES, "this robot's true inertials (over the scenario's)", None, "kg, m, kg m²"),
    Key("nominal_robot_file", PATH, "the robot file of this robot's nominal parameters: its robot file with "
                                    "other parameters only (`coopctl identify`'s `<name>_identified.toml`), "
                                    "its generated model current; `nominal_inertials` apply over it",
        Derived("the scenario's `nominal_robot_file` for a robot of the scenario's `robot_file`, else "
                "this robot's robot file")),
    Key("nominal_inertials", BODIES, "this robot's nominal inertials; robots of one model share one "
                                     "estimate, so theirs must agree", None, "kg, m, kg m²"),
))

_LAW = ForceLaw()
_REDUNDANCY = Redundancy()
CONTROLLER = Table((
    Key("adaptive", BOOLEAN, "adapt ϑ̂ by (18); false: Γ = 0", True),
    Key("K_p", GAIN, "K_p of (16): −K_p r", unit="N s/m, N m s/rad", range=POSITIVE, shape=N_O),
    Key("K_o", GAIN, "K_o of r = ė_o + K_o e_o", unit="1/s", range=POSITIVE, shape=N_O),
    Key("K_f", GAIN, f"the internal-force gain of (17); largest entry and cond(I + K_f) below "
                     f"{value_text(MAX_FORCE_GAIN)}", unit="–", range=POSITIVE, shape=N_LAMBDA,
        required='unless force_law = "integral"'),
    Key("Gamma", NUMBER_OR_NUMBERS, "Γ of (18): a number (× I) or one per parameter of the coupled "
                                    "base set", 0.5, range=NON_NEGATIVE),
    Key("lambda_Id", NUMBERS, "the desired internal force λ_Id, n_λ = n_o (m − 1)", unit="N, N m",
        shape=N_LAMBDA),
    Key("null_gain", NUMBER, "K_n: the rate at which a redundant robot's null-space motion is damped, "
                             "in its nominal inertia (MODEL §11)", _REDUNDANCY.null_gain, "1/s", POSITIVE),
    Key("posture_gain", NUMBER, "k_0: the rate of its secondary motion toward the posture",
        _REDUNDANCY.posture_gain, "1/s", NON_NEGATIVE),
    Key("limit_weight", NUMBER, "w: the joint-limit barrier's weight beside the posture",
        _REDUNDANCY.limit_weight, "–", NON_NEGATIVE),
    Key("kappa", CHOICE, "the internal-force feed-forward κ: the paper's term (m = 2 only), none, or "
                         "the model's", Derived('`"paper"`; `"model"` with force_law = "integral"'),
        options=("paper", "off", "model")),
    Key("force_law", CHOICE, "U_b = λ_Id − K_f e_I + F (17), or the integral law for measured "
                             "internal forces (`coopctl.control.force_law`)", "paper",
        options=("paper", "integral")),
), Variants("force_law", {"paper": (), "integral": (
    Key("K_fi", GAIN, "the integral gain on ∫e_I", 40.0, "1/s", POSITIVE, shape=N_LAMBDA),
    Key("K_fp", GAIN, "the proportional gain on e_I", 0.0, "–", NON_NEGATIVE, shape=N_LAMBDA),
    Key("force_estimator", BOOLEAN, "F with the robots' base parameters estimated online (false: the "
                                    "nominal ones)", _LAW.estimator),
    Key("estimator_weight", NUMBER, "w: the information a second of data brings", _LAW.estimator_weight,
        "1/s", POSITIVE),
    Key("estimator_prior", NUMBER, "p0: P(0) = p0 I", _LAW.estimator_prior, "–", POSITIVE),
    Key("estimator_filter", NUMBER, "T_e: the first-order filter of regressor and force (0: none)",
        _LAW.estimator_filter, "s", NON_NEGATIVE),
    Key("estimator_time", NUMBER, "τ_e: no step removes more than dt/τ_e of the error", _LAW.estimator_time,
        "s", POSITIVE),
)}))

PLANT = Table((
    Key("wheel_friction", NUMBER, "μ of the wheels on the ground in a plant with friction-limited wheels "
                                  "(MuJoCo's; the model plant's roll at any traction): 1 is rubber on a hard "
                                  "floor; 1000 stands for the model's rolling without slip", WHEEL_FRICTION,
        range=POSITIVE),
))

MONITOR = Table((
    Key("max_cond_J_e", NUMBER, "a run stops when cond(J_e) of a robot exceeds this", MAX_COND_J_E,
        range=POSITIVE),
    Key("max_closure_residual", NUMBER, "… when a gripper leaves its grasp point by this", 1e-4, "m, rad",
        POSITIVE),
    Key("min_abs_sin_heading", NUMBER, "… when |sin θ_i| of a robot with the paper's quasi-velocities "
                                       "falls below this", 0.05, range=NON_NEGATIVE),
    Key("max_state", NUMBER, "… when a state entry exceeds this", 1e6, range=POSITIVE),
))

METRICS = Table((
    Key("window", NUMBERS, "[start, end] of max_e_o_window and rms_e_o_window, inside the run; one "
                           "that a shorter --duration leaves becomes its second half",
        Derived("the run's second half"), "s", shape="2"),
))

SCENARIO = Table((
    NAME,
    Key("description", STRING, "one line on what the scenario is", ""),
    Key("robot_file", PATH, "the robots' robot file; its generated model must be current",
        required="unless every `[[robot]]` names its own"),
    Key("models", PATHS, "folders of generated models, searched first", []),
    Key("duration", NUMBER, "the simulated time, a whole number of steps", unit="s", range=POSITIVE),
    Key("dt", NUMBER, f"the RK4 step and control period, at least {value_text(MIN_DT)} s", 1e-3, "s", POSITIVE),
    Key("true_inertials", BODIES, "the plant's true inertials of the bodies given (the others: the "
                                  "robot file's)", None, "kg, m, kg m²"),
    Key("nominal_robot_file", PATH, "the robot file of the controller's nominal parameters for the robots of "
                                    "`robot_file`: that robot file with other parameters only (`coopctl "
                                    "identify`'s `<name>_identified.toml`), its generated model current; the plant "
                                    "keeps `robot_file`'s", Derived("`robot_file`")),
    Key("nominal_inertials", BODIES, "the controller's nominal inertials of the bodies given (the "
                                     "others: the nominal robot file's)", None, "kg, m, kg m²"),
    Key("desired", TABLE, "the desired object motion x_od(t)", table=DESIRED),
    Key("initial", TABLE, "the object's initial state", {}, table=INITIAL),
    Key("object", TABLE, "the object's true and nominal inertia", table=OBJECT),
    Key("robot", TABLES, "the robots that carry the object, at least two", table=ROBOT),
    Key("controller", TABLE, "gains and laws (MODEL §5)", table=CONTROLLER),
    Key("plant", TABLE, "what the plant adds to the model (its wheels' friction)", {}, table=PLANT),
    Key("monitor", TABLE, "the stop checks of a run", {}, table=MONITOR),
    Key("metrics", TABLE, "the metrics' window", {}, table=METRICS),
))

BODY_NOTE = ("A table of bodies (`true_inertials`, `nominal_inertials`) holds, per body of the robot "
             "file, a URDF-style inertial `{mass, com, inertia}`: mass [kg] ≥ 0, centre of mass [m] "
             "in the body frame, the 3×3 inertia [kg m²] about the centre of mass (symmetric, "
             "positive semi-definite, triangle inequality), checked as the robot file's are.")


def reference() -> str:
    """The Markdown reference of every scenario-file key."""
    lines = ["# Scenario-file keys", "",
             "Generated by `python -m coopctl.scenario.schema` from the declarations the "
             "validators use; do not edit it by hand. A scenario file is TOML; `n` is a robot's "
             "number of coordinates, n_ζ its quasi-velocities, n_o = 4 (planar4) or 6 (spatial6) the "
             "object's task space, n_λ = n_o (m − 1) for m robots. A gain is a number (× I), a "
             "list (the diagonal) or a matrix, symmetric.", "", BODY_NOTE, "",
             *markdown(SCENARIO, "Top level")]
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    print(reference(), end="")
