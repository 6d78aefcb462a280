"""What the exported C says about a controller: the step's inputs and outputs, the parameter
vector P and the state, each named, shaped and explained — read from the compiled step
function and the controller's layouts, so that the C follows the step as it is (any team,
any force law), and refused when the step has an input, output or block that nothing here
explains.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from coopctl.control.controller import MAX_GAP_PANELS, Controller, controller_step_functions
from coopctl.control.desired_motion import families, parameter_size
from coopctl.control.force_law import LAW_GAP_PERIODS
from coopctl.dynamics.grasps import spec_lever_arms
from coopctl.symbolic.layout import Layout

POSE = ("x", "y", "z", "phi")

INPUTS = {
    "x_o": "measured object pose in the world frame: [x, y, z, phi] [m, m, m, rad] (planar4), or "
           "[x, y, z, qw, qx, qy, qz], position [m] and unit quaternion (spatial6)",
    "xdot_o": "measured object velocity: the rate of x_o [m/s, m/s, m/s, rad/s] (planar4), or the "
              "twist [v; omega] in world axes [m/s, rad/s] (spatial6)",
    "q": "measured configuration of each robot, one robot a row: positions [m], angles [rad]",
    "theta_hat": "the estimate theta_hat on the coupled base set: the caller integrates the output "
                 "theta_hat_dot (theta_hat(0): coopctl_theta_hat0 of params_default.h)",
    "lambda_I": "measured internal force lambda_I (MODEL section 2) [N, N m]",
    "zeta_dot": "measured quasi-velocities of each robot, one robot a row (redundant robots' "
                "null-space law uses them; the integral force law's estimator differences them)",
}
"""The step's measured inputs (:func:`~coopctl.control.controller.controller_step_functions`)."""

OUTPUTS = {
    "tau": "actuator torques of each robot, one robot a row [N m]",
    "theta_hat_dot": "rate of the estimate, -Gamma Y^T r (paper (18)) [theta_hat's unit / s]",
    "U_a": "motion part of the generalised input, paper (16), in each robot's quasi-velocities",
    "U_b": "internal-force input (17): lambda_Id - K_f e_I + F, or the integral law's",
    "e_o": "tracking error x_o - x_od [m, m, m, rad]",
    "r": "filtered tracking error de_o/dt + K_o e_o (13)",
    "kappa": "kappa of (17) (0 unless kappa = \"paper\")",
}
"""The step's outputs but the next state (:data:`~coopctl.control.controller.STEP_OUTPUTS`)."""

PARAMETERS = {
    "dt": f"control period [s]: a call more than {LAW_GAP_PERIODS} dt after the integral force law's "
          "last sample restarts its sampling",
    "robot_nominal": "nominal standard inertial parameters, robot i's in column i [kg, kg m, kg m^2]",
    "object_nominal": "nominal object mass [kg] and yaw inertia [kg m^2]",
    "K_p": "gain K_p of the motion law (16)",
    "K_o": "gain K_o of r = de_o/dt + K_o e_o (13) [1/s]",
    "K_f": "internal-force gain K_f of (17)",
    "force_loop": "(I + K_f)^-1, for the model plant's rigid force loop",
    "K_fi": "integral gain K_fi of the integral force law [1/s]",
    "K_fp": "proportional gain K_fp of the integral force law",
    "integral_loop": "(I + K_fp)^-1, for the model plant's force loop",
    "estimator_weight": "the estimator's weight w [1/s]",
    "estimator_filter": "the estimator's filter time T_e [s]",
    "estimator_time": "the estimator's time tau_e [s]: no step removes more than dt/tau_e of the error",
    "gamma": "adaptation gains: the diagonal of Gamma, one per entry of theta_hat",
    "lambda_Id": "desired internal force lambda_Id [N, N m]",
    "desired": "desired motion",
    "posture": "a redundant robot's preferred joint positions q[3:], robot i's in column i [m, rad]",
    "null_gain": "K_n: the rate at which a redundant robot's null-space motion is damped [1/s]",
    "posture_gain": "k_0: the rate of its secondary motion toward the posture [1/s]",
    "limit_weight": "w: the weight of the joint-limit barrier beside the posture",
}
"""The blocks of P (:attr:`~coopctl.control.structure.ControllerStructure.parameter_layout`)."""

STATE = {
    "t": "time of the last call [s]",
    "x_od": "desired pose x_od there",
    "force_integral": "z, the integral of e_I",
    "robot_base_estimate": "pi_hat, the robots' estimated base parameters",
    "estimator_covariance": "the estimator's P (its lower triangle)",
    "estimator_regressor": "Phi_f, the filtered regressor",
    "estimator_force": "y_f, the filtered force",
    "law_time": "time of the force law's last sample [s]",
    "law_sampled": "1 once the force law has a sample",
    "zeta_dot_previous": "that sample's zeta_dot, robot i's in column i",
    "U_b_previous": "the U_b given at that sample",
}
"""The blocks of the state (:func:`~coopctl.control.controller.controller_state_layout`)."""

ACTUATORS = ("tau_l (left wheel)", "tau_r (right wheel)", "tau_1 (arm joint 1)", "tau_2 (arm joint 2)")
"""τ_i = (B¹_i)⁻¹ u_i in the order of :meth:`coopctl.control.law.ControlLaw.torques`."""


def _explained(meanings: Mapping[str, str], name: str, what: str) -> str:
    if name not in meanings:
        raise ValueError(f"the controller's {what} {name!r} has no description for the C export; "
                         f"add it to coopctl.deploy.interface")
    return meanings[name]


@dataclass(frozen=True)
class Port:
    """An input or output of the step: ``robots`` rows (0 for a plain vector) of ``size``
    entries; ``entries`` names each entry of a row (of every row, per robot, when the
    robots' models name them differently)."""

    name: str
    robots: int
    size: int
    meaning: str
    entries: tuple[tuple[str, ...], ...]

    @property
    def count(self) -> int:
        return self.size * max(self.robots, 1)

    def columns(self) -> list[str]:
        """The CSV columns of its entries: ``q[i][k]``, ``x_o[k]``, ``kappa``."""
        if self.robots:
            return [f"{self.name}[{i}][{k}]" for i in range(self.robots) for k in range(self.size)]
        return [f"{self.name}[{k}]" for k in range(self.size)] if self.size > 1 else [self.name]

    def declaration(self) -> str:
        shape = (f"[{self.robots}][{self.size}]" if self.robots else f"[{self.size}]" if self.size > 1 else "")
        return f"coopctl_real {self.name}{shape};"

    def values(self, value: np.ndarray) -> np.ndarray:
        """Its entries in C order (rows one after the other) from the Python step's array."""
        array = np.asarray(value, dtype=float)
        if array.size != self.count:
            raise ValueError(f"{self.name}: {array.size} values for {self.count} entries")
        return array.reshape(-1)


@dataclass(frozen=True)
class Block:
    """A block of P or of the state: ``stored`` reals from ``offset``, a ``rows`` × ``cols``
    matrix stored column-major, or only the entries ``pattern`` (row, column) of a sparse
    one; ``used``: whether the step reads it (a block of P only the model plant needs is not)."""

    name: str
    offset: int
    stored: int
    rows: int
    cols: int
    meaning: str
    entries: str
    pattern: tuple[tuple[int, int], ...] | None = None
    used: bool = True

    def storage(self) -> str:
        if self.pattern is not None:
            return "entries (row, col) " + " ".join(f"({r},{c})" for r, c in self.pattern)
        if self.rows * self.cols == 1:
            return "scalar"
        if self.cols == 1:
            return "vector"
        return f"{self.rows} x {self.cols}, column-major (entry (r, c) at offset + r + {self.rows} c)"


@dataclass(frozen=True)
class CInterface:
    """Everything the C files say about one controller, and its values for the scenario."""

    scenario: str
    description: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]
    parameters: tuple[Block, ...]
    state: tuple[Block, ...]
    work: Mapping[str, int]
    m: int
    n_theta: int
    max_gap_panels: int
    P: np.ndarray
    state0: np.ndarray
    theta_hat0: np.ndarray


def _internal_forces(grasps: Sequence[np.ndarray], n_lambda: int) -> tuple[str, ...]:
    """The components of λ_I (MODEL §2): the table's for two robots on the object's long axis,
    else for each robot i ≥ 2 the wrench it applies, balanced by robot 1 (object axes)."""
    if spec_lever_arms(grasps) is not None:
        return ("compression [N]", "shear [N]", "bending [N m]", "vertical shear [N]")
    return tuple(f"robot {i} {part}" for i in range(1, n_lambda // 4 + 1)
                 for part in ("f_x [N]", "f_y [N]", "f_z [N]", "tau_beta [N m]"))


def _per_robot(names: Sequence[Sequence[str]]) -> tuple[tuple[str, ...], ...]:
    """One row of names when every robot's model names its entries alike, else one per robot."""
    rows = tuple(tuple(n) for n in names)
    return rows[:1] if len(set(rows)) == 1 else rows


def _entries(controller: Controller) -> dict[str, tuple[tuple[str, ...], ...]]:
    """Each port's entry names."""
    structure = controller.structure
    robots = structure.team.robots
    forces = _internal_forces(structure.grasps, structure.n_lambda)
    zeta = _per_robot([rob.zeta_dot_names for rob in robots])
    return {"x_o": (POSE,), "xdot_o": (POSE,), "e_o": (POSE,), "r": (POSE,),
            "q": _per_robot([rob.coordinates for rob in robots]), "zeta_dot": zeta,
            "theta_hat": (tuple(structure.theta_names),), "theta_hat_dot": (tuple(structure.theta_names),),
            "lambda_I": (forces,), "U_b": (forces,), "kappa": (("kappa",),),
            "tau": _per_robot([ACTUATORS if rob.dims.quasi_velocities == len(ACTUATORS) else
                               tuple(f"actuator {k}" for k in range(rob.dims.quasi_velocities)) for rob in robots]),
            "U_a": (tuple(f"robot {i} {name}" for i, rob in enumerate(robots) for name in rob.zeta_dot_names),)}


def _port(name: str, array: np.ndarray, meanings: Mapping[str, str], what: str,
          entries: Mapping[str, tuple[tuple[str, ...], ...]]) -> Port:
    """A port shaped as the Python step's array is (one robot a row when 2-D)."""
    shape = np.shape(array)
    robots, size = (shape[0], shape[1]) if len(shape) == 2 else (0, int(np.prod(shape, dtype=int)))
    return Port(name, robots, size, _explained(meanings, name, what), entries.get(name, ()))


def _read_parameters(functions: Sequence[ca.Function]) -> set[int]:
    """The entries of P that any of the step's functions reads (its free symbols)."""
    read: set[int] = set()
    for f in functions:
        symbols = f.sx_in()
        used = {s.name() for s in ca.symvar(ca.veccat(*f.call(symbols)))}
        P = symbols[f.index_in("P")]
        read |= {k for k in range(P.numel()) if P[k].name() in used}
    return read


def _work_sizes(library: Path, names: Sequence[str]) -> dict[str, int]:
    """The scratch the generated functions ask for, as their own ``NAME_work`` reports it in
    the compiled library (the SX function's sizes are its virtual machine's, not the C's),
    the largest of each kind."""
    loaded = ctypes.CDLL(str(library))
    sizes = {key: 0 for key in ("arg", "res", "iw", "w")}
    for name in names:
        work = getattr(loaded, f"{name}_work")
        work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
        values = [ctypes.c_longlong(0) for _ in sizes]
        if work(*map(ctypes.byref, values)) != 0:
            raise RuntimeError(f"{name}_work in {library} failed")
        sizes = {key: max(sizes[key], value.value) for key, value in zip(sizes, values)}
    return sizes


def _blocks(layout: Layout, meanings: Mapping[str, str], what: str, entries: Mapping[str, str],
            read: set[int] | None = None) -> tuple[Block, ...]:
    blocks = []
    for name, (offset, (rows, cols)) in layout.blocks.items():
        span = range(layout.slice(name).start, layout.slice(name).stop)
        sparsity = layout.sparsity.get(name)
        pattern = None if sparsity is None else tuple(zip(*map(tuple, sparsity.get_triplet())))
        blocks.append(Block(name, offset, len(span), rows, cols, _explained(meanings, name, what),
                            entries.get(name, ""), pattern,
                            True if read is None else any(k in read for k in span)))
    return tuple(blocks)


def _parameter_entries(controller: Controller) -> dict[str, str]:
    structure, description = controller.structure, controller.description
    models = structure.team.models
    desired = description.desired
    defaults = families()[desired.family]
    names = {"robot_nominal": "; ".join(f"{rob.name}: {', '.join(rob.standard_names)}" for rob in models),
             "object_nominal": "m_o, I_o", "gamma": "as theta_hat",
             "lambda_Id": ", ".join(_internal_forces(structure.grasps, structure.n_lambda)),
             "desired": f"family {desired.family!r}: " + ", ".join(
                 key if parameter_size(v) == 1 else f"{key}[{parameter_size(v)}]" for key, v in defaults.items())}
    return names


def _state_entries(controller: Controller) -> dict[str, str]:
    models = controller.structure.team.models
    single = len(models) == 1
    return {"x_od": ", ".join(POSE),
            "robot_base_estimate": ", ".join(name if single else f"{rob.name}:{name}"
                                             for rob in models for name in rob.base_names)}


def c_interface(controller: Controller, scenario_name: str, description: str = "") -> CInterface:
    """The C interface of a controller: ports from its compiled step (names and order from the
    step function, shapes from the controller's arrays), blocks from its layouts."""
    step = controller.compiled["controller_step"]
    entries = _entries(controller)
    measured = [name for name in step.name_in() if name not in ("state", "t", "P")]
    inputs = tuple(_port(name, getattr(controller.input, name), INPUTS, "step input", entries) for name in measured)
    produced = [name for name in step.name_out() if name != "state_next"]
    outputs = tuple(_port(name, getattr(controller.output, name), OUTPUTS, "step output", entries)
                    for name in produced)
    functions = controller_step_functions(controller.structure)
    read = _read_parameters(functions)
    work = _work_sizes(controller.compiled.library, [f.name() for f in functions])
    return CInterface(
        scenario=scenario_name, description=description, inputs=inputs, outputs=outputs,
        parameters=_blocks(controller.structure.parameter_layout, PARAMETERS, "parameter block",
                           _parameter_entries(controller), read),
        state=_blocks(controller.state_layout, STATE, "state block", _state_entries(controller)),
        work=work, m=controller.description.m, n_theta=len(controller.theta_hat0), max_gap_panels=MAX_GAP_PANELS,
        P=np.array(controller.parameters), state0=np.array(controller.initial_state),
        theta_hat0=np.array(controller.theta_hat0))
