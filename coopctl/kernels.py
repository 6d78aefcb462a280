"""Find, build, load and verify the compiled kernels of a generated model; ``load_robot``.

Each kernel is a compiled CasADi function called through a ``FunctionBuffer``: the input
and output arrays are bound once, so a call costs a copy-in, the compiled code and a
copy-out (about a microsecond) instead of the ≈ 15 µs + 9 µs per argument of
``Function.__call__`` (PERF-NOTES).

    >>> rob = load_robot("paper")
    >>> M1 = rob.M1(q, rob.physical_defaults())
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from coopctl.build import compile_library
from coopctl.errors import InputError
from coopctl.inertial import body_parameters, parse_inertial
from coopctl.manifest import PROJECT_DIR, load_manifest, resolve_robot_file

GENERATED_DIR = PROJECT_DIR / "generated"


class Kernel:
    """A compiled function with numpy inputs and outputs, called without casadi's
    per-call overhead. ``kernel.function`` is the ``casadi.Function`` itself."""

    def __init__(self, function: ca.Function):
        self.function = function
        self.name = function.name()
        self._buffer, self._evaluate = function.buffer()
        self._inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._shapes = [function.size_out(i) for i in range(function.n_out())]
        for i, array in enumerate(self._inputs):
            self._buffer.set_arg(i, memoryview(array))
        for i, array in enumerate(self._outputs):
            self._buffer.set_res(i, memoryview(array))

    def __call__(self, *args: np.ndarray) -> np.ndarray | tuple[np.ndarray, ...]:
        if len(args) != len(self._inputs):
            raise TypeError(f"{self.name} takes {len(self._inputs)} arguments "
                            f"({', '.join(self.function.name_in())}), got {len(args)}")
        for i, (target, value) in enumerate(zip(self._inputs, args)):
            try:
                target[:] = value
            except ValueError:
                raise ValueError(f"{self.name}: argument {self.function.name_in(i)} must have "
                                 f"{target.size} entries, got shape {np.shape(value)}") from None
        self._evaluate()
        results = tuple(out.copy().reshape(shape, order="F") if shape[1] > 1 else out.copy()
                        for out, shape in zip(self._outputs, self._shapes))
        return results[0] if len(results) == 1 else results

    def __repr__(self) -> str:
        signature = ", ".join(self.function.name_in())
        return f"<kernel {self.name}({signature}) -> {', '.join(self.function.name_out())}>"


class ObjectKernels:
    """The carried object's kernels (SPEC §2): ``M_o(p_o)``, ``C_o(xdot_o, p_o)``,
    ``G_o(p_o)``, ``grasp_pose(x_o, grasp)``, ``J_io(x_o, grasp)``,
    ``J_io_dot(x_o, xdot_o, grasp)``, ``W(x_o, l_c)``, ``Y_o(xddot_r)``;
    ``p_o = [m_o, I_o]``, ``grasp = [a_x, a_y, a_z, β_0]``, ``l_c = [l_c1, l_c2]``."""

    NAMES = ("M_o", "C_o", "G_o", "grasp_pose", "J_io", "J_io_dot", "W", "Y_o")

    def __init__(self, kernels: Mapping[str, Kernel]):
        for name in self.NAMES:
            setattr(self, name, kernels[name])


class RobotKernels:
    """Compiled kernels of one generated robot model (see the README's Python API)."""

    NAMES = ("M", "C", "G", "kinetic_energy", "potential_energy", "A", "B", "H_bar",
             "H_bar_dot", "M1", "C1", "G1", "B1", "fk", "J_e", "J_e_dot", "Y", "Y_standard",
             "to_base")

    def __init__(self, directory: Path):
        self.directory = directory
        self.manifest = load_manifest(directory)
        self.name: str = self.manifest["robot"]
        self.robot_file = resolve_robot_file(self.manifest["robot_file"])
        self.quasi_velocities: str = self.manifest["quasi_velocities"]["choice"]
        self.geometry: dict[str, float] = self.manifest["geometry"]
        self.physical_names: list[str] = list(self.manifest["parameters"]["names"])
        self.base_names: list[str] = list(self.manifest["base_parameters"]["names"])
        self.base_definitions: dict[str, str] = dict(self.manifest["base_parameters"]["definitions"])
        self.base_map = np.array(self.manifest["base_parameters"]["map"])
        self._base_kept = list(self.manifest["base_parameters"]["kept"])
        library = compile_library(directory / self.manifest["library"]["source"],
                                  tuple(self.manifest["library"]["flags"]))
        self.library = library
        self.functions = {name: ca.external(name, str(library))
                          for name in self.manifest["functions"]}
        kernels = {name[len(self.name) + 1:]: Kernel(f) for name, f in self.functions.items()}
        for name in self.NAMES:
            setattr(self, name, kernels[name])
        self.object = ObjectKernels(kernels)

    # ---- parameters ------------------------------------------------------------------
    def physical_defaults(self) -> np.ndarray:
        """The robot file's standard parameters, in ``physical_names`` order."""
        return np.array(self.manifest["parameters"]["defaults"], dtype=float)

    def physical_from_inertials(self, inertials: Mapping[str, Mapping],
                                source: str | Path | None = None) -> np.ndarray:
        """Standard parameters from URDF-style inertials ``{body: {mass, com, inertia}}``;
        bodies left out keep the robot file's values."""
        names = self.physical_names
        values = self.physical_defaults()
        bodies: dict[str, list[str]] = {}
        for name in names:
            body, param = name.split(".", 1)
            bodies.setdefault(body, []).append(param)
        for body, table in inertials.items():
            if body not in bodies:
                raise InputError(source, body, f"unknown body; {self.name} has "
                                               f"{', '.join(bodies)}")
            inertial = parse_inertial(table, source, body)
            for param, value in zip(bodies[body], body_parameters(inertial, bodies[body],
                                                                  source, body)):
                values[names.index(f"{body}.{param}")] = value
        return values

    def to_base_numpy(self, p: np.ndarray) -> np.ndarray:
        return self.base_map @ np.asarray(p, dtype=float)

    def from_base(self, b: Sequence[float]) -> np.ndarray:
        """Standard parameters with the same dynamics as base parameters ``b``: each base
        parameter on the standard parameter it is led by, the rest zero."""
        p = np.zeros(len(self.physical_names))
        p[self._base_kept] = b
        return p

    def __repr__(self) -> str:
        return (f"<RobotKernels {self.name} ({self.quasi_velocities}): "
                f"{len(self.physical_names)} standard, {len(self.base_names)} base parameters>")


def find_model(robot: str | Path) -> Path:
    """A robot name under ``generated/`` or the path of a generated model directory."""
    path = Path(robot)
    if path.is_dir():
        return path
    candidate = GENERATED_DIR / str(robot)
    if candidate.is_dir():
        return candidate
    known = sorted(p.parent.name for p in GENERATED_DIR.glob("*/manifest.json")) if GENERATED_DIR.exists() else []
    raise InputError(None, None, f"no generated model {robot!r} (looked in {GENERATED_DIR}; "
                                 f"generated: {', '.join(p for p in known) or 'none'}); "
                                 "run `python -m modelgen generate ROBOT.toml`")


_CACHE: dict[Path, RobotKernels] = {}


def load_robot(robot: str | Path) -> RobotKernels:
    """The compiled kernels of a generated robot (built on first use, checked for staleness)."""
    directory = find_model(robot).resolve()
    if directory not in _CACHE:
        _CACHE[directory] = RobotKernels(directory)
    return _CACHE[directory]
