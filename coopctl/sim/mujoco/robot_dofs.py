"""Where one robot of a scene sits in MuJoCo's arrays (by the scene's names ``r{i}_…``,
:mod:`coopctl.sim.mujoco.mjcf`), and a state of its model written into them.

Coordinates as the model's (MODEL §1, §9): q = [x, y, θ, joints…], (x, y) the platform frame's
origin — the free joint's position — and θ its heading; ζ̇ = [v, ω, joint rates], v the forward
speed of the axle midpoint c (the ``unicycle`` quasi-velocities), or ẏ of the platform for the
paper's choice (``paper``: its origin is c, so v = ẏ / sin θ). The free joint's velocity is the
origin's in world axes and the angular velocity in the platform's.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from coopctl.model.body_tree import BodyTree

RESET_PENETRATION = 1e-6
"""Depth [m] the wheels and supports are pressed into the ground at a reset: MuJoCo leaves a
contact at exactly zero distance inactive."""
QUASI_VELOCITIES = ("unicycle", "paper")


@dataclass(frozen=True)
class RobotDofs:
    """Robot ``prefix``'s addresses in a compiled scene: its free joint's first qpos and qvel
    entries, its joints' in the order of q[3:], its wheels' hinges (left, right), its actuators
    in the order of τ, and its wheels' axles (platform axes, rows)."""

    tree: BodyTree
    base_q: int
    base_v: int
    joint_q: np.ndarray
    joint_v: np.ndarray
    wheel_v: np.ndarray
    actuators: np.ndarray
    axles: np.ndarray

    @classmethod
    def of(cls, model: mujoco.MjModel, tree: BodyTree, prefix: str) -> RobotDofs:
        def named(kind, name: str) -> int:
            index = mujoco.mj_name2id(model, kind, f"{prefix}{name}")
            if index < 0:
                raise ValueError(f"the scene has no {prefix}{name}")
            return index

        def joint(name: str) -> int:
            return named(mujoco.mjtObj.mjOBJ_JOINT, name)

        base = joint("base")
        coordinates = sorted((b.joint.coordinate, joint(b.joint.name))
                             for b in tree.bodies if b.joint is not None and b.joint.kind != "wheel")
        wheels = [joint(tree.bodies[b].joint.name) for b in tree.wheel_bodies]
        return cls(tree=tree, base_q=int(model.jnt_qposadr[base]), base_v=int(model.jnt_dofadr[base]),
                   joint_q=np.array([model.jnt_qposadr[j] for _, j in coordinates], dtype=int),
                   joint_v=np.array([model.jnt_dofadr[j] for _, j in coordinates], dtype=int),
                   wheel_v=np.array([model.jnt_dofadr[j] for j in wheels], dtype=int),
                   actuators=np.array([named(mujoco.mjtObj.mjOBJ_ACTUATOR, name) for name in tree.torques],
                                      dtype=int),
                   axles=np.array([tree.bodies[b].placement.rotation @ tree.bodies[b].joint.axis
                                   for b in tree.wheel_bodies]))

    @property
    def qpos_index(self) -> np.ndarray:
        """qpos entries [x, y, z, q_w, q_x, q_y, q_z, joints…]."""
        return np.concatenate([self.base_q + np.arange(7), self.joint_q])

    @property
    def qvel_index(self) -> np.ndarray:
        """qvel entries [v_x, v_y, v_z, ω_x, ω_y, ω_z (platform axes), joint rates…]."""
        return np.concatenate([self.base_v + np.arange(6), self.joint_v])

    @property
    def force_index(self) -> np.ndarray:
        """The dofs a generalized force in q coordinates acts on: the origin's x, y, the three
        rotations (a moment about the world vertical has components on all three when the
        platform is not exactly level), the joints."""
        return np.concatenate([self.base_v + np.array([0, 1, 3, 4, 5]), self.joint_v])

    @property
    def rolling(self) -> np.ndarray:
        """Per wheel (rows) a × ẑ / (r |a × ẑ|²), a its axle: the spin rate of a wheel rolling
        without slip is its centre's velocity (platform axes) dotted with this."""
        r = self.tree.wheels.radius
        return np.array([np.cross(a, [0.0, 0.0, 1.0]) / (r * (1 - a[2] ** 2)) for a in self.axles])

    def place(self, qpos: np.ndarray, qvel: np.ndarray, q: np.ndarray, zeta_dot: np.ndarray | None,
              quasi_velocities: str = "unicycle") -> None:
        """Write the configuration q, level on the ground (pressed in by
        :data:`RESET_PENETRATION`), and the velocities of ζ̇ (None: at rest) with the wheels
        rolling, into MuJoCo's qpos and qvel."""
        q = np.asarray(q, dtype=float)
        half = q[2] / 2
        qpos[self.base_q:self.base_q + 7] = [q[0], q[1], -RESET_PENETRATION, np.cos(half), 0.0, 0.0, np.sin(half)]
        qpos[self.joint_q] = q[3:]
        if zeta_dot is None:
            qvel[self.qvel_index] = 0.0
            qvel[self.wheel_v] = 0.0
            return
        zeta_dot = np.asarray(zeta_dot, dtype=float)
        forward = zeta_dot[0] / np.sin(q[2]) if quasi_velocities == "paper" else zeta_dot[0]
        omega = zeta_dot[1]
        cx, cy, _ = self.tree.wheels.midpoint
        local = np.array([forward + omega * cy, -omega * cx, 0.0])      # the origin's velocity, platform axes
        c, s = np.cos(q[2]), np.sin(q[2])
        qvel[self.base_v:self.base_v + 6] = [c * local[0] - s * local[1], s * local[0] + c * local[1], 0.0,
                                             0.0, 0.0, omega]
        qvel[self.joint_v] = zeta_dot[2:]
        for dof, centre, rolling in zip(self.wheel_v, self.tree.wheels.centres, self.rolling):
            qvel[dof] = (local + np.cross([0.0, 0.0, omega], centre)) @ rolling
