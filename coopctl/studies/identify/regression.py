"""The reduced equations of one robot, stacked over the samples of its filtered logs (MODEL §4, §9):

    M¹ζ̈ + C¹ζ̇ + F¹ζ̇ + G¹ = Y(q, ζ̇, ζ̇, ζ̈) π_b = B¹τ + J_gᵀ w

π_b the base parameters, Y the generated regressor taken at the measured rates (ζ̇_r = ζ̇,
ζ̈_r = ζ̈), B¹ the reduced input matrix and w the wrench the load exerts on the gripper (world
axes, about the gripper frame's origin; J_g the gripper frame's Jacobian) where the log has
one. The kernels are evaluated over all samples in one mapped call each.
"""
from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from coopctl.model.robot import RobotModel
from coopctl.symbolic.kernel import Kernel
from coopctl.studies.identify.filtering import FilteredLog


@lru_cache(maxsize=64)
def _map(function: ca.Function, samples: int, thread: int) -> Kernel:
    """The function mapped over ``samples``, its buffers bound once per thread."""
    return Kernel(function.map(samples))


def mapped(rob: RobotModel, kernel: str, *columns: np.ndarray) -> np.ndarray:
    """``kernel`` at every sample (rows of ``columns``): samples × its output's shape (one
    mapped call through bound buffers)."""
    samples = columns[0].shape[0]
    out = _map(rob.functions[kernel], samples, threading.get_ident())(*(np.asarray(c, dtype=float).T
                                                                          for c in columns))
    if out.ndim == 1:
        out = out[:, None]
    rows = out.shape[0]
    return out.reshape(rows, samples, -1, order="C").transpose(1, 0, 2) if out.shape[1] != samples else out.T


@dataclass(frozen=True)
class Equations:
    """Per sample (axis 0): the regressor Y (n_ζ × n_b), the generalized forces
    u = B¹τ + J_gᵀw (n_ζ), B¹ (n_ζ × n_ζ), the load's share J_gᵀw (n_ζ) and the filtered
    torques τ (n_ζ); ``counts`` the samples of each log, in order."""

    Y: np.ndarray
    u: np.ndarray
    B1: np.ndarray
    load: np.ndarray
    tau: np.ndarray
    counts: tuple[int, ...]

    @property
    def samples(self) -> int:
        return self.u.shape[0]

    def torques(self, base: np.ndarray) -> np.ndarray:
        """The torques the base parameters ``base`` predict: B¹⁻¹(Y π_b − J_gᵀw), per sample."""
        return np.linalg.solve(self.B1, (self.Y @ base - self.load)[..., None])[..., 0]


def equations(rob: RobotModel, logs: Sequence[FilteredLog]) -> Equations:
    """The stacked equations of ``logs`` (module docstring)."""
    parts = []
    for log in logs:
        Y = mapped(rob, "Y", log.q, log.zeta_dot, log.zeta_dot, log.zeta_ddot)
        B1 = mapped(rob, "B1", log.q)
        load = np.zeros_like(log.tau)
        if log.gripper_wrench is not None:
            J = mapped(rob, "gripper_jacobian", log.q)
            R = mapped(rob, "gripper_pose", log.q)[:, :3, :3]
            force = np.einsum("kij,kj->ki", R, log.gripper_wrench[:, :3])
            moment = np.einsum("kij,kj->ki", R, log.gripper_wrench[:, 3:])
            load = np.einsum("kji,kj->ki", J, np.hstack([force, moment]))
        u = np.einsum("kij,kj->ki", B1, log.tau) + load
        parts.append((Y, u, B1, load, log.tau))
    Y, u, B1, load, tau = (np.concatenate(block) for block in zip(*parts))
    return Equations(Y, u, B1, load, tau, tuple(log.samples for log in logs))
