"""The compiled C kernels agree with the symbolic expressions of the generator to 1e-10
(MODEL §7): each kernel output against sympy's own evaluation of the derived polynomial."""
import numpy as np
import pytest
import sympy as sp

from conftest import ROBOTS, random_parameters, random_q, relative_error
from modelgen.kinematics import COORDINATES, VELOCITIES
from modelgen.nonholonomic import ZETA_DOT
from modelgen.object_model import derive_object_model
from modelgen.parameters import PARAMETER_NAMES
from modelgen.regressor import ZETA_DDOT_R, ZETA_DOT_R
from modelgen.robot_file import load_robot_file
from modelgen.robot_model import derive_robot_model

ARGUMENTS = {"q": COORDINATES, "qdot": VELOCITIES, "zeta_dot": ZETA_DOT,
             "zeta_dot_r": ZETA_DOT_R, "zeta_ddot_r": ZETA_DDOT_R, "p": PARAMETER_NAMES}


def _symbolic(ring, arr, inputs):
    symbols = [sp.Symbol(n, real=True) for name in inputs for n in ARGUMENTS[name]]
    exprs = sp.Matrix(np.atleast_2d(np.vectorize(ring.to_sympy, otypes=[object])(arr)))
    return sp.lambdify(symbols, exprs, "numpy")


@pytest.mark.parametrize("robot_name", ["paper", "long_arm"])
def test_kernels_match_symbolic(robot_name, paper, generated_long_arm):
    from coopctl.kernels import load_robot
    rob = paper if robot_name == "paper" else load_robot(generated_long_arm)
    model = derive_robot_model(load_robot_file(ROBOTS / f"{robot_name}.toml"))
    lag, red = model.lagrangian, model.reduced
    cases = {
        "M": (lag.inertia_matrix, ["q", "p"]), "C": (lag.coriolis_matrix, ["q", "qdot", "p"]),
        "G": (lag.gravity_vector, ["q", "p"]), "M1": (red.M1, ["q", "p"]),
        "C1": (red.C1, ["q", "zeta_dot", "p"]), "G1": (red.G1, ["q", "p"]),
        "B1": (red.B1, ["q"]), "H_bar": (red.H_bar, ["q"]), "fk": (model.kinematics.gripper_pose, ["q"]),
        "J_e": (model.J_e, ["q"]), "J_e_dot": (model.J_e_dot, ["q", "zeta_dot"]),
        "Y_standard": (model.regressor_standard, ["q", "zeta_dot", "zeta_dot_r", "zeta_ddot_r"]),
        "kinetic_energy": (np.array([lag.kinetic_energy]), ["q", "qdot", "p"]),
    }
    rng = np.random.default_rng(40)
    for name, (arr, inputs) in cases.items():
        symbolic = _symbolic(model.ring, arr, inputs)
        kernel = getattr(rob, name)
        for _ in range(100):
            values = {"q": random_q(rob, rng), "p": random_parameters(rob, rng),
                      **{k: rng.normal(size=len(ARGUMENTS[k]))
                         for k in ("qdot", "zeta_dot", "zeta_dot_r", "zeta_ddot_r")}}
            args = [values[i] for i in inputs]
            expected = np.array(symbolic(*np.concatenate(args)), dtype=float)
            got = np.asarray(kernel(*args), dtype=float)
            assert relative_error(got.reshape(-1), expected.reshape(got.shape).reshape(-1)) < 1e-10, name


def test_object_kernels_match_symbolic(paper):
    model = derive_object_model()
    ring = model.ring
    rng = np.random.default_rng(41)
    pose = [ring.to_sympy(p) for p in model.grasp_pose]
    names = ["x_o", "y_o", "z_o", "phi", "a_x", "a_y", "a_z", "beta_0"]
    f = sp.lambdify([sp.Symbol(n, real=True) for n in names], pose, "numpy")
    for _ in range(100):
        x_o, grasp = rng.normal(size=4), rng.normal(size=4)
        assert relative_error(paper.object.grasp_pose(x_o, grasp), np.array(f(*x_o, *grasp))) < 1e-12
