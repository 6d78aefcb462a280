"""One robot's logs: what identification reads, validated, every refusal naming the file, the
array or column and the reason (exit status 2 on the command line).

Two forms, one row per sample, uniformly sampled:

- ``.npz`` (what ``coopctl drive`` writes as ``trajectory.npz``): ``t`` (N,) [s]; ``q`` (N, n)
  the coordinates [x, y, θ, joints] (MODEL §1, §9); ``zeta_dot`` (N, n − 1) the
  quasi-velocities [v, ω, joint rates]; ``tau`` (N, n − 1) the torques applied, in the
  model's order (left wheel, right wheel, then the joints) [N m, N]; optionally
  ``gripper_wrench`` (N, 6), the wrench [f; m] the load exerts on the gripper, in the gripper
  frame's axes, about its origin (a wrist force/torque sensor's reading moved there),
  ``tau_held`` (true when ``tau[k]`` is a command held from t_k to t_k+1, as a digital loop
  holds it — coopctl's MuJoCo drive — rather than a torque measured at t_k) and ``robot``,
  the model's name (checked).
- ``.csv`` (a real robot's, ROS ``JointState`` names): a header row, then numbers: ``t``;
  ``<joint>.position`` for every joint coordinate (q[3:]); ``<joint>.velocity`` for every joint
  coordinate and both wheel joints (the wheels' spin rates [rad/s]); ``<joint>.effort`` for
  every torque (the wheels and the joints); optionally ``gripper.fx, gripper.fy, gripper.fz,
  gripper.mx, gripper.my, gripper.mz`` as the npz's ``gripper_wrench``. Columns may come in
  any order; others are ignored. The platform's x, y, θ are not needed: the dynamics of the
  unicycle quasi-velocities are free of them (MODEL §1), so they are set to 0; v and ω follow
  from the wheel rates by the rolling relation (:meth:`~coopctl.model.body_tree.BodyTree.wheel_rates`).
"""
from __future__ import annotations

import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from coopctl.model.body_tree import body_tree
from coopctl.model.robot import RobotModel
from coopctl.model_format.errors import InputError

TRAJECTORY = "trajectory.npz"
REQUIRED = ("t", "q", "zeta_dot", "tau")
WRENCH = "gripper_wrench"
HELD = "tau_held"
WRENCH_COLUMNS = tuple(f"gripper.{c}" for c in ("fx", "fy", "fz", "mx", "my", "mz"))
SAMPLING_TOLERANCE = 0.01
"""A log's steps may differ from their mean by this fraction of it (a real robot's jitter)."""


@dataclass(frozen=True)
class RobotLog:
    """One robot's log (see the module docstring), checked against its model."""

    source: Path
    t: np.ndarray
    q: np.ndarray
    zeta_dot: np.ndarray
    tau: np.ndarray
    gripper_wrench: np.ndarray | None = None
    tau_held: bool = False

    @property
    def dt(self) -> float:
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))

    def rows(self, begin: int, end: int) -> RobotLog:
        """The samples begin … end − 1."""
        cut = slice(begin, end)
        return replace(self, t=self.t[cut], q=self.q[cut], zeta_dot=self.zeta_dot[cut], tau=self.tau[cut],
                       gripper_wrench=None if self.gripper_wrench is None else self.gripper_wrench[cut])

    def arrays(self, robot: str) -> dict[str, np.ndarray]:
        """The npz form's arrays."""
        out = {"t": self.t, "q": self.q, "zeta_dot": self.zeta_dot, "tau": self.tau, "robot": np.array(robot)}
        if self.gripper_wrench is not None:
            out[WRENCH] = self.gripper_wrench
        if self.tau_held:
            out[HELD] = np.array(True)
        return out


def _names(items: list[str]) -> str:
    return ", ".join(items[:6]) + (", …" if len(items) > 6 else "")


def check_log(log: RobotLog, rob: RobotModel) -> RobotLog:
    """``log`` when its shapes are ``rob``'s, every entry finite and its times uniformly
    increasing; else the first problem, named."""
    source, n = log.source, rob.dims.coordinates
    arrays = {"t": log.t, "q": log.q, "zeta_dot": log.zeta_dot, "tau": log.tau}
    if log.gripper_wrench is not None:
        arrays[WRENCH] = log.gripper_wrench
    widths = {"q": (n, f"{rob.name} has {n} coordinates ({_names(rob.coordinates)})"),
              "zeta_dot": (n - 1, f"{rob.name} has {n - 1} quasi-velocities ({_names(rob.zeta_dot_names)})"),
              "tau": (n - 1, f"{rob.name} has {n - 1} torques"),
              WRENCH: (6, "a wrench has 6 entries [f; m]")}
    if log.t.ndim != 1:
        raise InputError(source, "t", f"expected one time per sample, got an array of shape {log.t.shape}")
    for name, values in arrays.items():
        if name == "t":
            continue
        width, why = widths[name]
        if values.ndim != 2 or values.shape[1] != width:
            raise InputError(source, name, f"has shape {values.shape}, expected (samples, {width}): {why} "
                                           "— a log of another robot?")
        if values.shape[0] != log.t.size:
            raise InputError(source, name, f"has {values.shape[0]} samples, but t has {log.t.size}")
    for name, values in arrays.items():
        bad = np.flatnonzero(~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1))
        if bad.size:
            raise InputError(source, name, f"sample {bad[0]} (of {values.shape[0]}) is not finite "
                                           f"({bad.size} such samples)")
    if log.t.size < 3:
        raise InputError(source, "t", f"{log.t.size} samples: a log needs many more")
    steps = np.diff(log.t)
    if steps.min() <= 0:
        k = int(np.argmin(steps))
        raise InputError(source, "t", f"times must increase: sample {k + 1} is at {log.t[k + 1]:g} s, "
                                      f"after {log.t[k]:g} s")
    mean = (log.t[-1] - log.t[0]) / (log.t.size - 1)
    if np.abs(steps - mean).max() > SAMPLING_TOLERANCE * mean:
        k = int(np.argmax(np.abs(steps - mean)))
        raise InputError(source, "t", f"not uniformly sampled: the step at sample {k} is {steps[k]:g} s, the "
                                      f"mean {mean:g} s (more than {SAMPLING_TOLERANCE:.0%} apart); resample it")
    return log


def _npz(path: Path, rob: RobotModel) -> RobotLog:
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        raise InputError(path, None, f"unreadable or not an npz file ({error})") from None
    for name in REQUIRED:
        if name not in arrays:
            raise InputError(path, name, f"missing array; a log has {', '.join(REQUIRED)} "
                                         f"(and optionally {WRENCH})")
    if "robot" in arrays and str(arrays["robot"]) != rob.name:
        raise InputError(path, "robot", f"a log of robot {str(arrays['robot'])!r}, not of {rob.name!r}")
    numbers = {}
    for name in (*REQUIRED, WRENCH):
        if name in arrays:
            if not np.issubdtype(arrays[name].dtype, np.number):
                raise InputError(path, name, f"expected numbers, got {arrays[name].dtype}")
            numbers[name] = np.asarray(arrays[name], dtype=float)
    held = arrays.get(HELD, np.array(False))
    if held.shape != () or held.dtype != bool:
        raise InputError(path, HELD, f"expected one boolean, got an array of shape {held.shape} ({held.dtype})")
    return RobotLog(path, numbers["t"], numbers["q"], numbers["zeta_dot"], numbers["tau"], numbers.get(WRENCH),
                    bool(held))


def csv_columns(rob: RobotModel) -> dict[str, list[str]]:
    """The CSV layout's columns for ``rob``: time, positions, velocities, efforts, wrench."""
    tree = body_tree(rob)
    joints = list(rob.coordinates[3:])
    wheels = [tree.bodies[b].joint.name for b in tree.wheel_bodies]
    return {"time": ["t"], "position": [f"{j}.position" for j in joints],
            "velocity": [f"{j}.velocity" for j in wheels + joints],
            "effort": [f"{j}.effort" for j in tree.torques], "wrench": list(WRENCH_COLUMNS)}


def _csv(path: Path, rob: RobotModel) -> RobotLog:
    if rob.quasi_velocities != "unicycle":
        raise InputError(path, None, f"a CSV log needs the unicycle quasi-velocities (MODEL §1); {rob.name} has "
                                     f"{rob.quasi_velocities!r}: write the npz form with q and zeta_dot")
    try:
        with path.open(encoding="utf-8") as handle:
            header = [name.strip() for name in handle.readline().strip().split(",")]
            table = np.loadtxt(handle, delimiter=",", ndmin=2)
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, None, f"unreadable ({error})") from None
    except ValueError as error:
        raise InputError(path, None, f"not a table of numbers below its header ({error})") from None
    if table.size and table.shape[1] != len(header):
        raise InputError(path, None, f"the header has {len(header)} columns, the rows {table.shape[1]}")
    columns = csv_columns(rob)
    index = {name: k for k, name in enumerate(header)}
    for group in ("time", "position", "velocity", "effort"):
        missing = [c for c in columns[group] if c not in index]
        if missing:
            raise InputError(path, missing[0], f"missing column ({len(missing)} of the {group} columns missing: "
                                               f"{_names(missing)}); {rob.name}'s are {_names(columns[group])}")
    given = [c for c in columns["wrench"] if c in index]
    if given and len(given) < 6:
        raise InputError(path, next(c for c in columns["wrench"] if c not in index),
                         "missing column: a wrench has all six of " + ", ".join(columns["wrench"]))

    def take(names: list[str]) -> np.ndarray:
        return table[:, [index[c] for c in names]] if table.size else np.zeros((0, len(names)))

    t = take(columns["time"])[:, 0]
    joints = take(columns["position"])
    rates = take(columns["velocity"])
    q = np.hstack([np.zeros((t.size, 3)), joints])
    wheel_rates = body_tree(rob).wheel_rates()
    platform = np.linalg.solve(wheel_rates, rates[:, :2].T).T
    zeta_dot = np.hstack([platform, rates[:, 2:]])
    return RobotLog(path, t, q, zeta_dot, take(columns["effort"]), take(columns["wrench"]) if given else None)


def read_log(path: str | Path, rob: RobotModel) -> RobotLog:
    """The log at ``path`` (``.npz`` or ``.csv``, or a folder holding a ``trajectory.npz``), checked against ``rob`` (:func:`check_log`)."""
    path = Path(path)
    if path.is_dir() and (path / TRAJECTORY).is_file():
        path = path / TRAJECTORY                   # a folder `coopctl drive` wrote
    if not path.is_file():
        raise InputError(path, None, "no such log file" if not path.exists() else "a folder, not a log file")
    if path.suffix.lower() == ".npz":
        return check_log(_npz(path, rob), rob)
    if path.suffix.lower() == ".csv":
        return check_log(_csv(path, rob), rob)
    raise InputError(path, None, "a log is an .npz (coopctl's trajectory.npz) or a .csv file")
