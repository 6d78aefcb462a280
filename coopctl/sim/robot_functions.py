"""One robot's share of the closed loop as a CasADi function of its own (MODEL §3–§5, §11).

The closed loop of m robots is a sum over robots plus a few n_o × n_o steps on the object.
Each robot's share — its kinematics through the grasp, its reference motion and law (the
null-space torque of a redundant robot), its reduced dynamics with the plant's and the
nominal parameters, its part of the regressor products, torques and monitors — is one
function per distinct robot model, generated once and called once per robot of that model
(the grasp is an input), so that the generated code does not grow with the team: gcc's
time grows faster than the size of a function, and one function holding every robot took
12 s to compile for eight robots and minutes for sixteen. The caller keeps the calls as
calls in the generated C where a function serves several calls, and inlines a function it
calls once (a team of two: nothing to share, and a call costs its arguments' copies);
arguments that are contiguous slices of the caller's inputs (q_i, the parameters π_i,
the disturbance) are passed by pointer.

Inputs of both functions (per robot i of this model, grasp g_i):

    q (n_q), grasp, x_o, ẋ_o (the task space's pose and velocity), p (standard parameters of
    the plant), disturbance [bias; amplitude; ω; ϕ] (2 n_q + 2), t, ẋ_or, ẍ_or, r (n_o
    each), theta (this model's base parameters ϑ_k, from ϑ̂), theta_d (this robot's bias ϑ_di);
    a redundant robot's velocity ``nu`` and preferred ``posture``, and the null-space law's
    ``null_gain``, ``posture_gain`` k_0 and its rate ``posture_gain_rate`` (on the desired
    motion's clock), ``limit_weight``

``state`` → inertia, force (see :class:`~coopctl.dynamics.coupled.RobotTerms`), Y_theta,
YT_s, H_s (see :class:`~coopctl.dynamics.regressor.RegressorTerms`), q_dot = H̄_i ζ̇_i, and for a
redundant robot accel_map, accel_offset (ζ̈_i = accel_offset + accel_map ẍ_o).
``outputs`` (another input, ``p_nominal``, unless κ is ``off``) → inertia, force, Y_theta,
wrench_map, wrench_offset, torque_map (B¹_i)⁻¹J_ieᵀ, torque_null (B¹_i)⁻¹u_ni (redundant),
zeta_dot, closure (max |gripper pose − grasp pose|), cond_J_e, accel_map, accel_offset
(ζ̈_i = accel_offset + accel_map ẍ_o, every robot), and the nominal model's inertia, force,
wrench_map and wrench_offset (no disturbance).

For the integral force law (:mod:`coopctl.control.force_law`), whose state derivative needs the
internal force, ``state`` also takes ``p_nominal`` and returns wrench_map, wrench_offset and
the nominal model's terms; with the estimator both functions take ``p_estimate`` (E π̂_k,
this model's estimate on standard parameters) and the nominal model's terms are those of
the guarded estimate (:func:`~coopctl.control.force_law.guarded_parameters`). ``force_regressor``
(q, grasp, x_o, ẋ_o, ẍ_o) → J_ie⁺ᵀ Y_i(q_i, ζ̇_i, ζ̇_i, ζ̈_i), ζ̈_i = L_i ẍ_o + L̇_i ẋ_o: the
estimator's regressor block, called once the object's acceleration is known. ``plant`` (q,
grasp, x_o, ẋ_o, p, disturbance, t, [nu,] tau) → inertia, force, wrench_map, wrench_offset,
q_dot, zeta_dot, accel_map, accel_offset: the torque-driven plant's terms under the
applied torques τ_i (MODEL §11), for the held loop (:mod:`coopctl.sim.held_loop`).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca

from coopctl.control.force_law import guarded_parameters, robot_force_regressor
from coopctl.control.law import ControlLaw
from coopctl.control.null_space import secondary_motion
from coopctl.dynamics.chain import GraspedRobot, gripper_pose, pose_mismatch, redundancy
from coopctl.dynamics.coupled import RobotDynamics, RobotTerms
from coopctl.dynamics.regressor import RegressorTerms, reference_motion, robot_regressor_terms
from coopctl.dynamics.task import TaskSpace
from coopctl.model.robot import RobotModel
from coopctl.symbolic.linalg import condition_number

DISTURBANCE_SIZE = 2
"""A disturbance d_i = bias + amplitude ∘ sin(ω t + ϕ) is 2 vectors in q coordinates and ω, ϕ."""
NOMINAL_OUTPUTS = ("inertia_nominal", "force_nominal", "wrench_map_nominal", "wrench_offset_nominal")


def disturbance(d: ca.SX, t: ca.SX, n: int) -> ca.SX:
    """d_i(t) = bias + amplitude ∘ sin(ω t + ϕ) from its parameters [bias; amplitude; ω; ϕ]."""
    return d[0:n] + d[n:2 * n] * ca.sin(d[2 * n] * t + d[2 * n + 1])


PER_ROBOT_INPUTS = ("q", "grasp", "p", "disturbance", "theta_d", "p_nominal", "nu", "posture", "tau")
"""Inputs of one robot each; the others (the object's state, t, the tracking quantities, the
model's ϑ_k and the null-space gains) are shared by the robots of one call."""


@dataclass(frozen=True)
class RobotShare:
    """What the state derivative and the outputs both take of one robot: the grasped robot,
    the law's regressor products and null-space torque, and the plant's dynamics' terms."""

    robot: GraspedRobot
    regressor: RegressorTerms
    null_torque: ca.SX | None
    terms: RobotTerms


class RobotFunctions:
    """The per-robot functions of one robot model in one closed-loop structure, for calls
    that take ``count`` robots of the model at once (each per-robot input and output
    stacked horizontally over them): two robots in one function overlap in the processor
    (their sin, cos, square roots and divisions are independent), which makes a call of
    two about 10 % cheaper than two calls of one."""

    def __init__(self, rob: RobotModel, task: TaskSpace, n_base: int, nominal: bool,
                 internal_force: bool = False, estimate: bool = False):
        """``n_base``: this model's base parameters; ``nominal``: whether the outputs need
        the nominal model (κ other than ``off``); ``internal_force``: whether the state
        derivative needs the internal force (the integral law); ``estimate``: whether the
        nominal model is the guarded estimate (the integral law's estimator)."""
        self.rob, self.task = rob, task
        self.n_base = n_base
        self.redundant = redundancy(rob, task) > 0
        self.nominal = nominal or internal_force or self.redundant
        self.internal_force = internal_force
        self.estimate = estimate
        n_q, n = rob.dims.coordinates, task.size
        self.input_sizes = {"q": n_q, "grasp": task.grasp_size, "x_o": task.pose_size, "xdot_o": n,
                            "p": rob.dims.standard, "disturbance": DISTURBANCE_SIZE * n_q + 2, "t": 1,
                            "xdot_or": n, "xddot_or": n, "r": n, "theta": n_base, "theta_d": n_q}
        if self.redundant:
            self.input_sizes |= {"nu": rob.dims.quasi_velocities, "posture": n_q - 3, "null_gain": 1,
                                 "posture_gain": 1, "posture_gain_rate": 1, "limit_weight": 1}
        self.nominal_sizes = ({"p_nominal": rob.dims.standard} if self.nominal else {}) | \
                             ({"p_estimate": rob.dims.standard} if estimate else {})

    def _function(self, kind: str, count: int, sizes: dict[str, int],
                  share: Callable[[dict[str, ca.SX]], dict[str, ca.SX]]) -> ca.Function:
        """``share`` (one robot's inputs ``sizes`` → its outputs) for ``count`` robots in one function."""
        x = {name: ca.SX.sym(name, size, count if name in PER_ROBOT_INPUTS else 1)
             for name, size in sizes.items()}
        shares = [share({name: value[:, j] if name in PER_ROBOT_INPUTS else value
                         for name, value in x.items()}) for j in range(count)]
        y = {name: ca.horzcat(*(out[name] for out in shares)) for name in shares[0]}
        return ca.Function(f"{kind}_terms_{self.rob.name}_{count}", list(x.values()), list(y.values()),
                           list(x), list(y), {"cse": True})

    def _grasped(self, x: dict[str, ca.SX]) -> GraspedRobot:
        return GraspedRobot.at(self.rob, self.task, x["q"], x["x_o"], x["xdot_o"], x["grasp"], x.get("nu"))

    def _motion(self, x: dict[str, ca.SX]) -> RobotShare:
        """:class:`RobotShare` of one robot at its inputs ``x``: the law's reference motion
        (with the secondary motion of a redundant robot) and the true dynamics (disturbed)."""
        robot = self._grasped(x)
        secondary = (secondary_motion(self.rob, x["q"], robot.zeta_dot, x["posture"], x["posture_gain"],
                                      x["limit_weight"], x["posture_gain_rate"]) if self.redundant else None)
        reference = reference_motion(robot, x["xdot_or"], x["xddot_or"], secondary)
        null_inertia = self.rob.symbolic["M1"](x["q"], x["p_nominal"]) if self.redundant else None
        regressor = robot_regressor_terms(robot, reference, x["theta"], x["theta_d"], x["r"], null_inertia)
        null = ControlLaw.null_torque(regressor, x.get("null_gain"))
        d = disturbance(x["disturbance"], x["t"], self.rob.dims.coordinates)
        return RobotShare(robot, regressor, null, RobotDynamics(robot, x["p"], d, null).terms)

    @property
    def dissipative(self) -> bool:
        """Whether the robot dissipates power the object's sliding variable does not show:
        through its null-space damping or its joints' friction."""
        return self.redundant or "F1" in self.rob.symbolic

    def _dissipation(self, share: RobotShare, x: dict[str, ca.SX]) -> ca.SX:
        """K_n (P s)ᵀ M̂¹ (P s) + sᵀ F¹ s: what the robot dissipates beside rᵀ K_p r (MODEL §11)."""
        s = share.regressor.s
        power = ca.SX(0)
        if self.redundant:
            power = power + x["null_gain"] * ca.dot(share.regressor.null_sliding, share.regressor.null_momentum)
        if "F1" in self.rob.symbolic:
            power = power + ca.mtimes([s.T, self.rob.symbolic["F1"](x["p"]), s])
        return power

    def _nominal_terms(self, share: RobotShare, x: dict[str, ca.SX]) -> dict[str, ca.SX]:
        """The nominal model's terms (no disturbance; the law's own null-space torque): of
        ``p_nominal``, or of the guarded estimate ``p_estimate``."""
        p = x["p_nominal"]
        if self.estimate:
            p = guarded_parameters(self.rob, x["q"], x["p_estimate"], p)
        nominal = RobotDynamics(share.robot, p, ca.SX.zeros(self.rob.dims.coordinates), share.null_torque).terms
        return dict(zip(NOMINAL_OUTPUTS, (nominal.inertia, nominal.force, nominal.wrench_map,
                                          nominal.wrench_offset)))

    def _acceleration(self, robot: GraspedRobot, terms: RobotTerms) -> dict[str, ca.SX]:
        """ζ̈_i = accel_offset + accel_map ẍ_o: the chain's L_i and L̇_i ẋ_o of a square robot,
        the terms' of a redundant one (whose ζ̈_i the wrench at its gripper does not change)."""
        if self.redundant:
            return {"accel_map": terms.accel_map, "accel_offset": terms.accel_offset}
        return {"accel_map": robot.L, "accel_offset": robot.L_dot_xdot_o}

    @lru_cache(maxsize=None)
    def state(self, count: int = 1) -> ca.Function:
        """What the state derivative needs of ``count`` robots (see the module docstring)."""
        def share(x):
            motion = self._motion(x)
            terms, regressor = motion.terms, motion.regressor
            y = {"inertia": terms.inertia, "force": terms.force, "Y_theta": regressor.Y_theta,
                 "YT_s": regressor.YT_s, "H_s": regressor.H_s, "q_dot": motion.robot.q_dot}
            if self.redundant:
                y.update(accel_map=terms.accel_map, accel_offset=terms.accel_offset)
            if self.dissipative:
                y["dissipation"] = self._dissipation(motion, x)
            if self.internal_force:
                y.update(wrench_map=terms.wrench_map, wrench_offset=terms.wrench_offset,
                         **self._nominal_terms(motion, x))
            return y
        return self._function("state", count, self.input_sizes | (self.nominal_sizes if self.internal_force
                                                                   or self.redundant else {}), share)

    @lru_cache(maxsize=None)
    def force_regressor(self, count: int = 1) -> ca.Function:
        """The estimator's regressor blocks of ``count`` robots (see the module docstring)."""
        def share(x):
            robot = self._grasped(x)
            zeta_ddot = (x["zeta_ddot"] if self.redundant else
                         ca.mtimes(robot.L, x["xddot_o"]) + robot.L_dot_xdot_o)
            return {"force_regressor": robot_force_regressor(robot, zeta_ddot)}
        names = ("q", "grasp", "x_o", "xdot_o", "nu") if self.redundant else ("q", "grasp", "x_o", "xdot_o")
        sizes = {name: self.input_sizes[name] for name in names}
        extra = {"zeta_ddot": self.rob.dims.quasi_velocities} if self.redundant else {"xddot_o": self.task.size}
        return self._function("regressor", count, sizes | extra, share)

    @lru_cache(maxsize=None)
    def plant(self, count: int = 1) -> ca.Function:
        """The torque-driven plant's terms of ``count`` robots (see the module docstring)."""
        def share(x):
            robot = self._grasped(x)
            d = disturbance(x["disturbance"], x["t"], self.rob.dims.coordinates)
            applied = ca.mtimes(self.rob.symbolic["B1"](x["q"]), x["tau"])
            terms = RobotDynamics(robot, x["p"], d, applied).terms
            return {"inertia": terms.inertia, "force": terms.force, "wrench_map": terms.wrench_map,
                    "wrench_offset": terms.wrench_offset, "q_dot": robot.q_dot, "zeta_dot": robot.zeta_dot,
                    **self._acceleration(robot, terms)}
        names = ("q", "grasp", "x_o", "xdot_o", "p", "disturbance", "t") + (("nu",) if self.redundant else ())
        sizes = {name: self.input_sizes[name] for name in names} | {"tau": self.rob.dims.quasi_velocities}
        return self._function("plant", count, sizes, share)

    @lru_cache(maxsize=None)
    def outputs(self, count: int = 1) -> ca.Function:
        """What the recorded outputs need of ``count`` robots (see the module docstring)."""
        grasp_pose = self.task.object_kernels(self.rob.symbolic)["grasp_pose"]

        def share(x):
            motion = self._motion(x)
            robot, terms, regressor = motion.robot, motion.terms, motion.regressor
            closure = pose_mismatch(self.task, gripper_pose(self.rob, self.task, x["q"]),
                                    grasp_pose(x["x_o"], x["grasp"]))
            y = {"inertia": terms.inertia, "force": terms.force, "Y_theta": regressor.Y_theta,
                 "wrench_map": terms.wrench_map, "wrench_offset": terms.wrench_offset,
                 "torque_map": robot.torque_map, "zeta_dot": robot.zeta_dot,
                 "closure": ca.mmax(ca.fabs(closure)), "cond_J_e": condition_number(robot.J_ie),
                 **self._acceleration(robot, terms)}
            if self.redundant:
                y["torque_null"] = ca.solve(self.rob.symbolic["B1"](x["q"]), motion.null_torque)
                s = regressor.s
                y["sMs"] = ca.mtimes([s.T, self.rob.symbolic["M1"](x["q"], x["p"]), s])
            if self.nominal:
                y.update(self._nominal_terms(motion, x))
            return y
        return self._function("output", count, self.input_sizes | self.nominal_sizes, share)
