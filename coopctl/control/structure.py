"""What a controller's compiled code is a function of, and the vector of what it is not.

The structure (number of robots and their models, grasps, coupled base set, κ setting,
desired-motion family, the blocks of the force gains, the force law) is baked into the
generated code; values (gains, nominal inertials, desired-motion parameters, dt) are the
entries of the parameter vector P (:attr:`ControllerStructure.parameter_layout`), so one
compiled controller serves every description of the same structure. Compiled code is cached
by a key of the structure (:meth:`ControllerStructure.compiled_once`).
"""
from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from coopctl.control.description import ControllerDescription, ForceLaw
from coopctl.control.desired_motion import DesiredMotion
from coopctl.control.force_law import IntegralForceLaw
from coopctl.control.law import ControlLaw
from coopctl.dynamics.base_set import coupled_base_parameters
from coopctl.dynamics.chain import CoupledKinematics, redundancy
from coopctl.dynamics.task import TASK_SPACES, TaskSpace
from coopctl.dynamics.team import Team
from coopctl.model.robot import load_robot
from coopctl.model_format.errors import InputError, StaleModelError
from coopctl.model_format.identifiability import BaseParameters
from coopctl.symbolic.compiled import CompiledFunctions, compile_for_key
from coopctl.symbolic.layout import Layout


def force_gain_blocks(K_f: np.ndarray) -> tuple[tuple[int, ...], ...]:
    """The diagonal blocks of a force gain K_f (the connected components of its nonzeros,
    each in increasing order): (I + K_f)⁻¹ has the same blocks. A scalar or diagonal gain has
    n_λ blocks of one."""
    n = K_f.shape[0]
    block = list(range(n))

    def root(i: int) -> int:
        while block[i] != i:
            i = block[i]
        return i

    for i, j in zip(*np.nonzero(K_f)):
        block[root(i)] = root(j)
    members: dict[int, list[int]] = {}
    for i in range(n):
        members.setdefault(root(i), []).append(i)
    return tuple(tuple(b) for b in sorted(members.values()))


class ControllerStructure:
    """Everything about a controller that is baked into its compiled code (module docstring):
    the team, the task space, the grasps, the coupled base set and the law; the blocks of the
    force gain K_f (default one dense block)."""

    def __init__(self, team: Team, grasps: Sequence[np.ndarray], kappa: str, desired: DesiredMotion,
                 force_blocks: Sequence[Sequence[int]] | None = None, force_law: str = "paper",
                 estimator: bool = False, task: TaskSpace = TASK_SPACES["planar4"]):
        self.team = team
        self.m = team.m
        self.task = task
        self.grasps = tuple(np.asarray(g, dtype=float) for g in grasps)
        self.kappa = kappa
        self.desired = desired
        self.redundant = tuple(redundancy(rob, task) > 0 for rob in team.robots)
        self.base: BaseParameters = coupled_base_parameters(team, self.grasps, task)
        self.law = ControlLaw(self.base, kappa, task)
        self.n_lambda = task.size * (self.m - 1)
        self.force_blocks = (tuple(tuple(b) for b in force_blocks) if force_blocks is not None
                             else (tuple(range(self.n_lambda)),))
        rows = [i for b in self.force_blocks for i in b for _ in b]
        self.force_sparsity = ca.Sparsity.triplet(self.n_lambda, self.n_lambda, rows,
                                                  [j for b in self.force_blocks for _ in b for j in b])
        self.force_law = force_law
        self.integral = (IntegralForceLaw(team, self.n_lambda, estimator, self.force_sparsity)
                         if force_law == "integral" else None)
        n_o, n = task.size, len(self.base.kept)
        self.parameter_layout = (Layout("P").add("dt", 1)
                                 .add_per_robot("robot_nominal", [rob.dims.standard for rob in team.robots])
                                 .add("object_nominal", len(task.object_parameters))
                                 .add("K_p", n_o, n_o).add("K_o", n_o, n_o))
        if self.integral is None:
            (self.parameter_layout.add("K_f", self.n_lambda, self.n_lambda, self.force_sparsity)
             .add("force_loop", self.n_lambda, self.n_lambda, self.force_sparsity))
        else:
            self.integral.add_parameters(self.parameter_layout)
        (self.parameter_layout.add("gamma", n).add("lambda_Id", self.n_lambda)
         .add("desired", desired.vector_size()))
        if any(self.redundant):
            (self.parameter_layout.add_per_robot("posture", [rob.dims.coordinates - 3 for rob in team.robots])
             .add("null_gain", 1).add("posture_gain", 1).add("limit_weight", 1))
        self._lock = threading.Lock()
        self._compiled: dict[str, CompiledFunctions] = {}

    @property
    def theta_names(self) -> list[str]:
        return self.base.names

    # ---- numeric values of the inputs ----------------------------------------------
    def parameter_values(self, description: ControllerDescription) -> dict[str, object]:
        """The blocks of P for a description of this structure (gains, nominal inertials, dt,
        desired motion, the null-space law's posture and gains), by name."""
        g = description.gains
        n_theta = len(self.base.kept)
        if np.ndim(g.Gamma) and len(g.Gamma) != n_theta:
            raise InputError(description.source, "controller.Gamma",
                             f"expected a number or a list of {n_theta} gains (one per parameter "
                             f"of the coupled base set: {', '.join(self.base.names)}), "
                             f"got {len(g.Gamma)}")
        gamma = np.broadcast_to(np.asarray(g.Gamma, dtype=float) if description.adaptive else 0.0,
                                (n_theta,))
        gains, loop_gain = description.force_gains()
        loop = self._loop_inverse(loop_gain)
        force = {**gains, **({"force_loop": loop} if self.integral is None
                             else self.integral.parameter_values(description.force_law, loop))}
        values = {"dt": description.dt, "robot_nominal": [r.nominal_parameters for r in description.robots],
                  "object_nominal": description.object_nominal, "K_p": g.K_p, "K_o": g.K_o, **force,
                  "gamma": gamma, "lambda_Id": g.lambda_Id, "desired": description.desired.vector()}
        if any(self.redundant):
            null = description.redundancy
            values.update(posture=[np.zeros(rob.dims.coordinates - 3) if r.posture is None else r.posture
                                   for rob, r in zip(self.team.robots, description.robots)],
                          null_gain=null.null_gain, posture_gain=null.posture_gain, limit_weight=null.limit_weight)
        return values

    def parameters(self, description: ControllerDescription) -> np.ndarray:
        """P of a description of this structure (:meth:`parameter_values`, packed)."""
        return self.parameter_layout.pack(self.parameter_values(description))

    def _loop_inverse(self, K: np.ndarray) -> np.ndarray:
        """(I + K)⁻¹ of a gain with the structure's blocks, block by block."""
        loop = np.zeros_like(K)
        for block in map(list, self.force_blocks):
            loop[np.ix_(block, block)] = np.linalg.inv(np.eye(len(block)) + K[np.ix_(block, block)])
        return loop

    def theta_hat0(self, description: ControllerDescription) -> np.ndarray:
        """ϑ̂(0): the nominal model on the coupled base set, biases 0."""
        full = self.team.full_parameters([r.nominal_parameters for r in description.robots],
                                         description.object_nominal,
                                         [np.zeros(rob.dims.coordinates) for rob in self.team.robots])
        return self.base.matrix() @ full

    # ---- symbolic ------------------------------------------------------------------
    def kinematics(self, x_o: ca.SX, xdot_o: ca.SX, qs: Sequence[ca.SX],
                   nus: Sequence[ca.SX | None] | None = None) -> CoupledKinematics:
        """The closed chain at (x_o, ẋ_o, q_1 … q_m) (and the redundant robots' velocities ν_i)."""
        return CoupledKinematics(self.team, self.task, self.grasps, x_o, xdot_o, tuple(qs),
                                 None if nus is None else tuple(nus))

    # ---- compiled code -------------------------------------------------------------
    def compiled_once(self, part: str, names: list[str], build: Callable[[], Sequence[ca.Function]],
                      key: dict | None = None) -> CompiledFunctions:
        """The functions ``names`` of this structure's ``part`` compiled from ``build()`` —
        cached by source hash, and by the structure's :meth:`key` (with ``key``'s entries),
        so that a warm start builds no expressions — and loaded once per structure, under its
        lock, whichever thread asks first."""
        with self._lock:
            if part not in self._compiled:
                self._compiled[part] = compile_for_key(self.stem(part), {**self.key(), **(key or {})},
                                                       names, build)
            return self._compiled[part]

    def key(self) -> dict:
        """What this structure's generated code depends on besides the code generator's sources."""
        key = {"models": [rob.manifest["sources"] for rob in self.team.robots], "task": self.task.name,
               "grasps": [g.tolist() for g in self.grasps], "kappa": self.kappa,
               "desired": self.desired.family, "force_blocks": [list(b) for b in self.force_blocks]}
        if self.integral is not None:
            key["force_law"] = {"law": self.force_law, "estimator": self.integral.estimator}
        return key

    def stem(self, kind: str) -> str:
        """The file stem of this structure's generated code, ``kind_<models>_m<m>`` (and the
        integral force law's ``_integral`` or ``_integral_estimator``)."""
        law = "" if self.integral is None else "_integral" + ("_estimator" if self.integral.estimator else "")
        return f"{kind}_{'_'.join(rob.name for rob in self.team.models)}_m{self.m}{law}"


_STRUCTURES: dict[tuple, ControllerStructure] = {}
_STRUCTURES_LOCK = threading.Lock()


def structure_of(team: Team, grasps: Sequence[np.ndarray], kappa: str, desired: DesiredMotion,
                 force_blocks: Sequence[Sequence[int]] | None = None, force_law: str = "paper",
                 estimator: bool = False, task: TaskSpace = TASK_SPACES["planar4"]) -> ControllerStructure:
    """The (cached) controller structure. Built once under a lock, so threads that ask for it
    together share one structure (and, through its own lock, one compilation)."""
    blocks = None if force_blocks is None else tuple(tuple(b) for b in force_blocks)
    estimator = estimator and force_law == "integral"
    key = (team.robots, task.name, tuple(tuple(g) for g in grasps), kappa, desired.family, blocks, force_law,
           estimator)
    with _STRUCTURES_LOCK:
        if key not in _STRUCTURES:
            _STRUCTURES[key] = ControllerStructure(team, grasps, kappa, desired, blocks, force_law, estimator, task)
        return _STRUCTURES[key]


def load_team(description: ControllerDescription) -> Team:
    """The robots' generated models (libraries built on first use); a stale one is refused
    naming the description's file and the robot."""
    robots = []
    for i, robot in enumerate(description.robots):
        try:
            robots.append(load_robot(robot.model, robot.robot_file))
        except StaleModelError as error:
            raise InputError(description.source, f"robot[{i}].robot_file", str(error)) from None
    return Team(tuple(robots))


def controller_structure(description: ControllerDescription, team: Team | None = None) -> ControllerStructure:
    """The structure of a description (its robots' models loaded unless ``team`` is given); a
    robot with fewer quasi-velocities than the task has directions is refused (the set-up step
    names the directions it misses)."""
    team = team if team is not None else load_team(description)
    task = description.task_space
    for i, rob in enumerate(team.robots):
        if rob.dims.quasi_velocities < task.size:
            raise InputError(description.source, f"robot[{i}].robot_file",
                             f"{rob.name} cannot realise the object's {task.name} task: its gripper has "
                             f"{rob.dims.quasi_velocities} quasi-velocities for the task's {task.size} directions")
    law: ForceLaw = description.force_law
    gains = description.force_gains()[0].values()
    return structure_of(team, [r.grasp for r in description.robots], description.kappa, description.desired,
                        force_gain_blocks(sum(np.abs(g) for g in gains)), law.law, law.estimator, task)
