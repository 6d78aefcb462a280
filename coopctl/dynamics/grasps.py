"""The object's side of the closed chain: grasp Jacobians, the minimum-norm distribution of
an object force to the grippers and the internal-force basis W (MODEL §2, §11).

For two robots grasping a ``planar4`` object on its long axis from either side, W is the
table of MODEL §2 (compression, shear, bending, vertical shear). For any other grasp set, W
has, for each robot i ≥ 2, n_o columns: the wrench robot i applies (in the object's axes)
balanced by robot 1, ``W_i = [−J_1o⁻ᵀ J_ioᵀ R̄; 0; …; R̄ (rows of robot i); …]`` with R̄ the
task space's rotation of wrenches (:meth:`~coopctl.dynamics.task.TaskSpace.rotation`): a
basis of null(J_oᵀ) of dimension n_o (m − 1) that turns with the object. Everything is
applied robot by robot with n_o × n_o systems, so that the cost is linear in m.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cached_property

import casadi as ca
import numpy as np

from coopctl.dynamics.task import PLANAR4, TaskSpace
from coopctl.symbolic.linalg import cholesky_solve, symmetric_triple_product

N_OBJECT = PLANAR4.size
"""The paper's task space: x_o = [x, y, z, φ], a gripper wrench [f_x, f_y, f_z, τ_β]."""


def spec_lever_arms(grasps: Sequence[np.ndarray]) -> tuple[float, float] | None:
    """(l_c1, l_c2) when the grasps are MODEL §2's: two robots on the object's long axis on
    either side of its centre; None otherwise."""
    if len(grasps) != 2:
        return None
    (a1, b1, *_), (a2, b2, *_) = grasps
    if b1 == 0.0 and b2 == 0.0 and a1 < 0.0 < a2:
        return -float(a1), float(a2)
    return None


class ObjectGrasps:
    """The object's side of the closed chain at x_o: the grasp Jacobians J_io (MODEL §2),
    J_oᵀJ_o = Σ J_ioᵀJ_io, the minimum-norm distribution (J_oᵀ)⁺ and the internal-force
    basis W (see the module docstring), each applied robot by robot, so that the cost is
    linear in the number of robots; the dense n_o m-row matrices only on request (tests,
    paper (11))."""

    def __init__(self, task: TaskSpace, symbolic: Mapping[str, ca.Function], x_o: ca.SX,
                 grasps: Sequence[np.ndarray]):
        """``symbolic``: a robot model's kernels, which hold the object's."""
        self.task, self.x_o = task, x_o
        self.grasps = tuple(grasps)
        self.m = len(self.grasps)
        self.n = task.size
        self.n_lambda = self.n * (self.m - 1)
        self.lever = spec_lever_arms(self.grasps) if task is PLANAR4 else None
        self._table = symbolic["W"] if self.lever is not None else None
        J_io = task.object_kernels(symbolic)["J_io"]
        self.J_io = [J_io(x_o, g) for g in self.grasps]

    @cached_property
    def gram(self) -> ca.SX:
        """J_oᵀ J_o = Σ J_ioᵀ J_io (n_o × n_o, symmetric positive definite)."""
        identity = ca.SX.eye(self.n)
        return sum((symmetric_triple_product(J, identity) for J in self.J_io), ca.SX.zeros(self.n, self.n))

    def distribution(self, f: ca.SX) -> list[ca.SX]:
        """The blocks J_io (J_oᵀJ_o)⁻¹ f of (J_oᵀ)⁺ f: the minimum-norm gripper wrenches
        that exert the object-space force f."""
        a = cholesky_solve(self.gram, f)
        return [ca.mtimes(J, a) for J in self.J_io]

    @cached_property
    def J_o(self) -> ca.SX:
        return ca.vertcat(*self.J_io)

    @cached_property
    def J_oT_pinv(self) -> ca.SX:
        """(J_oᵀ)⁺ = J_o (J_oᵀ J_o)⁻¹ (n_o m × n_o)."""
        return cholesky_solve(self.gram, self.J_o.T).T

    @cached_property
    def _rotation(self) -> ca.SX:
        return self.task.rotation(self.x_o)

    @cached_property
    def W(self) -> ca.SX:
        """Internal-force basis, J_oᵀ W = 0 (see the module docstring), as a dense matrix."""
        if self.lever is not None:
            return self._table(self.x_o, ca.DM(self.lever))
        R = self._rotation
        columns = []
        for i in range(1, self.m):
            block = ca.SX.zeros(self.n * self.m, self.n)
            block[0:self.n, :] = -ca.solve(self.J_io[0].T, ca.mtimes(self.J_io[i].T, R))
            block[self.n * i:self.n * (i + 1), :] = R
            columns.append(block)
        return ca.horzcat(*columns)

    def internal_wrenches(self, lam: ca.SX) -> list[ca.SX]:
        """The blocks (W λ)_i of the gripper wrenches of internal force λ: for the general
        basis R̄ λ_i for robot i ≥ 2, and −J_1o⁻ᵀ Σ_i J_ioᵀ R̄ λ_i for robot 1."""
        if self.lever is not None:
            Wl = ca.mtimes(self.W, lam)
            return [Wl[self.n * i:self.n * (i + 1), :] for i in range(self.m)]
        R = self._rotation
        others = [ca.mtimes(R, lam[self.n * (i - 1):self.n * i, :]) for i in range(1, self.m)]
        moment = sum((ca.mtimes(J.T, w) for J, w in zip(self.J_io[1:], others)), 0)
        return [-ca.solve(self.J_io[0].T, moment), *others]

    def internal_force_coordinates(self, wrenches: Sequence[ca.SX]) -> ca.SX:
        """λ = −(WᵀW)⁻¹ Wᵀ F_e: the internal force a force sensor reads from the gripper
        wrenches F_e (blocks, each n_o × k) (MODEL §2). For the general basis without forming
        W: Wλ = −(F_e − J_o (J_oᵀJ_o)⁻¹ J_oᵀ F_e) (W spans null(J_oᵀ), the orthogonal
        complement of the range of J_o) and its block of robot i ≥ 2 is R̄ λ_i, so
        λ_i = −R̄ᵀ (F_ie − J_io (J_oᵀJ_o)⁻¹ Σ_j J_joᵀ F_je): one n_o × n_o system for any m."""
        if self.lever is not None:
            W = self.W
            return -cholesky_solve(ca.mtimes(W.T, W), ca.mtimes(W.T, ca.vertcat(*wrenches)))
        moment = sum((ca.mtimes(J.T, F) for J, F in zip(self.J_io, wrenches)), 0)
        w = cholesky_solve(self.gram, moment)
        R = self._rotation
        return ca.vertcat(*(-ca.mtimes(R.T, F - ca.mtimes(J, w))
                            for J, F in zip(self.J_io[1:], wrenches[1:])))
