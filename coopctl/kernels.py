"""Find, build, load and verify the compiled kernels of a generated model; ``load_robot``.

Each kernel is a compiled CasADi function called through a ``FunctionBuffer``: the input
and output arrays are bound once, so a call costs a copy-in, the compiled code and a
copy-out (about a microsecond) instead of the ≈ 15 µs + 9 µs per argument of
``Function.__call__`` (PERF-NOTES).

    >>> rob = load_robot("paper")
    >>> M1 = rob.M1(q, rob.physical_defaults())
"""
from __future__ import annotations

import os
import threading
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from coopctl.build import load_functions
from coopctl.errors import InputError
from coopctl.inertial import body_parameters, parse_inertial
from coopctl.manifest import PROJECT_DIR, load_manifest, resolve_robot_file

GENERATED_DIR = PROJECT_DIR / "generated"


def model_folders() -> list[Path]:
    """Where generated models are looked up by name: ``generated/``, then the folders of
    ``COOPCTL_MODELS`` (separated like PATH)."""
    extra = [Path(p) for p in os.environ.get("COOPCTL_MODELS", "").split(os.pathsep) if p]
    return [GENERATED_DIR, *extra]


class Kernel:
    """A compiled function with numpy inputs and outputs, called without casadi's
    per-call overhead. ``kernel.function`` is the ``casadi.Function`` itself.

    Each thread calling a kernel gets its own input and output buffers (created on its
    first call), so one kernel may be shared by threads: the function is the immutable
    model, the buffers the per-thread data."""

    def __init__(self, function: ca.Function):
        self.function = function
        self.name = function.name()
        self._sizes_in = [function.nnz_in(i) for i in range(function.n_in())]
        self._shapes = [function.size_out(i) for i in range(function.n_out())]
        sparse = [function.name_out(i) for i, (r, c) in enumerate(self._shapes)
                  if function.nnz_out(i) != r * c]
        if sparse:
            raise ValueError(f"{self.name}: outputs {sparse} are sparse; densify them")
        self._local = threading.local()

    def _buffers(self) -> tuple[list[np.ndarray], list[np.ndarray], object]:
        """This thread's (inputs, outputs, evaluate), bound once."""
        bound = getattr(self._local, "bound", None)
        if bound is None:
            buffer, evaluate = self.function.buffer()
            inputs = [np.zeros(n) for n in self._sizes_in]
            outputs = [np.zeros(r * c) for r, c in self._shapes]
            for i, array in enumerate(inputs):
                buffer.set_arg(i, memoryview(array))
            for i, array in enumerate(outputs):
                buffer.set_res(i, memoryview(array))
            bound = self._local.bound = (inputs, outputs, evaluate, buffer)
        return bound[:3]

    def __call__(self, *args: np.ndarray) -> np.ndarray | tuple[np.ndarray, ...]:
        results = tuple(out.copy() for out in self.views(*args))
        return results[0] if len(results) == 1 else results

    def views(self, *args: np.ndarray) -> tuple[np.ndarray, ...]:
        """The outputs as views of this thread's buffers, without a copy: valid until this
        thread's next call (for large outputs consumed at once)."""
        inputs, outputs, evaluate = self._buffers()
        if len(args) != len(inputs):
            raise TypeError(f"{self.name} takes {len(inputs)} arguments "
                            f"({', '.join(self.function.name_in())}), got {len(args)}")
        for i, (target, value) in enumerate(zip(inputs, args)):
            if isinstance(value, np.ndarray) and value.ndim > 1:
                value = value.ravel(order="F")     # CasADi matrices are column-major
            try:
                target[:] = value
            except ValueError:
                raise ValueError(f"{self.name}: argument {self.function.name_in(i)} must have "
                                 f"{target.size} entries, got shape {np.shape(value)}") from None
        evaluate()
        return tuple(out.reshape(shape, order="F") if shape[1] > 1 else out
                     for out, shape in zip(outputs, self._shapes))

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
             "H_bar_dot", "M1", "C1", "G1", "B1", "fk", "J_e", "J_e_dot", "J_e_inv", "J_e_det",
             "Y", "Y_standard", "to_base")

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
        self.functions, self.library = load_functions(
            directory / self.manifest["library"]["source"], list(self.manifest["functions"]),
            tuple(self.manifest["library"]["flags"]))
        kernels = {name[len(self.name) + 1:]: Kernel(f) for name, f in self.functions.items()}
        for name in self.NAMES:
            setattr(self, name, kernels[name])
        self.object = ObjectKernels(kernels)

    @cached_property
    def symbolic(self) -> dict[str, ca.Function]:
        """The same functions as SX (deserialized), to inline into larger CasADi expressions
        such as the closed loop; keys as the kernel attributes (``"M1"``, ``"J_io"``, …)."""
        functions = ca.FileDeserializer(str(self.directory / f"{self.name}_kernels.casadi")).unpack()
        return {f.name()[len(self.name) + 1:]: f for f in functions}

    # ---- parameters ------------------------------------------------------------------
    @cached_property
    def body_parameter_names(self) -> dict[str, list[str]]:
        """Each body's parameters, ``{"platform": ["m", "mx", …], "wheel": ["m", "Iyy", "Izz"], …}``."""
        bodies: dict[str, list[str]] = {}
        for name in self.physical_names:
            body, param = name.split(".", 1)
            bodies.setdefault(body, []).append(param)
        return bodies

    def physical_defaults(self) -> np.ndarray:
        """The robot file's standard parameters, in ``physical_names`` order."""
        return np.array(self.manifest["parameters"]["defaults"], dtype=float)

    def physical_from_inertials(self, inertials: Mapping[str, Mapping],
                                source: str | Path | None = None,
                                base: np.ndarray | None = None) -> np.ndarray:
        """Standard parameters from URDF-style inertials ``{body: {mass, com, inertia}}``;
        bodies left out keep their values in ``base`` (default: the robot file's). A key may
        carry a prefix for error messages (``"true_inertials.link2"``): the body is its last
        part."""
        names = self.physical_names
        values = self.physical_defaults() if base is None else np.array(base, dtype=float)
        bodies = self.body_parameter_names
        for key, table in inertials.items():
            body = key.rsplit(".", 1)[-1]
            if body not in bodies:
                raise InputError(source, key, f"unknown body; {self.name} has "
                                              f"{', '.join(bodies)}")
            inertial = parse_inertial(table, source, key)
            for param, value in zip(bodies[body], body_parameters(inertial, bodies[body],
                                                                  source, key)):
                values[names.index(f"{body}.{param}")] = value
        return values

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
    """A robot name (see :func:`model_folders`) or the path of a generated model directory."""
    path = Path(robot)
    if path.is_dir():
        return path
    for folder in model_folders():
        if (folder / str(robot) / "manifest.json").exists():
            return folder / str(robot)
    known = sorted(p.parent.name for f in model_folders() for p in f.glob("*/manifest.json"))
    raise InputError(None, None, f"no generated model {robot!r} (looked in "
                                 f"{', '.join(map(str, model_folders()))}; generated: "
                                 f"{', '.join(known) or 'none'}); "
                                 "run `python -m modelgen generate ROBOT.toml`")


_CACHE: dict[Path, RobotKernels] = {}
_CACHE_LOCK = threading.Lock()


def load_robot(robot: str | Path) -> RobotKernels:
    """The compiled kernels of a generated robot (built on first use, checked for staleness),
    loaded once per process even when threads ask together."""
    directory = find_model(robot).resolve()
    with _CACHE_LOCK:
        if directory not in _CACHE:
            _CACHE[directory] = RobotKernels(directory)
        return _CACHE[directory]
