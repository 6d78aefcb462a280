"""Read and validate a scenario TOML file (MODEL §5, §6).

A scenario names its robot file (or one per robot), lists each robot's grasp and initial
heading, states the plant's true inertials and disturbances and the controller's nominal
model and gains, the desired motion, the duration and the step. Everything is checked here,
before any model is compiled, against the keys of :mod:`coopctl.scenario.schema`; the file's
errors are refused together, each naming the file, the key and the reason. The result is
plain data (:class:`Scenario`); :func:`coopctl.sim.setup.setup` compiles it.
"""
from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopctl.control.description import ControlledRobot, ControllerDescription, ForceLaw, Gains, Redundancy
from coopctl.control.desired_motion import DesiredMotion
from coopctl.dynamics.task import PLANAR4, TASK_SPACES, TaskSpace
from coopctl.model.robot import find_model, standard_from_inertials
from coopctl.model_format.errors import InputError, StaleModelError, notice
from coopctl.model_format.files import file_kind
from coopctl.model_format.input_file import read_toml as read_toml_file
from coopctl.model_format.limits import NAME_PATTERN
from coopctl.model_format.manifest import load_manifest
from coopctl.scenario.keys import NUMBERS
from coopctl.scenario.schema import MAX_FORCE_GAIN, MIN_DT, SCENARIO
from coopctl.scenario.section import Section, collected, depends_on
from coopctl.sim.description import Disturbance, ObjectSchedule, PlantDescription, PlantRobot, Scenario
from coopctl.sim.monitor import MonitorLimits

SCENARIO_DIR = Path(__file__).resolve().parent / "shipped"
MIN_GRASP_DISTANCE = 1e-3
WINDOW_SLACK = 1e-9
"""A window may end this far [s] past the run's end (its end written as the duration)."""
LOG = logging.getLogger(__name__)


def find_scenario(name_or_path: str | Path) -> Path:
    """A scenario file, or the name of one shipped with coopctl (a bare name, so that a
    folder of the same name in the working folder — ``results`` of an earlier run, say — does
    not hide it)."""
    path = Path(name_or_path)
    kind = file_kind(path)
    if kind == "a file":
        return path
    bare = path.suffix == "" and len(path.parts) == 1
    if bare and (SCENARIO_DIR / f"{path.name}.toml").is_file():
        return SCENARIO_DIR / f"{path.name}.toml"
    if kind is not None:
        raise InputError(path, None, f"is {kind}, not a scenario file")
    if not bare:
        raise InputError(path, None, "scenario file does not exist")
    known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
    raise InputError(None, None, f"no scenario {str(name_or_path)!r}: not a file, and not one of {known}")


@dataclass(frozen=True)
class _Model:
    """A robot file and the generated model found for it (read from its manifest only)."""

    robot_file: Path
    folder: Path
    quasi_velocities: str
    coordinates: int
    rates: int                     # quasi-velocities n_ζ (and torques)
    planar_pose: bool              # the paper's 4-D gripper pose [x, y, z, β] is generated
    standard_names: list[str]
    defaults: np.ndarray
    joint_ranges: np.ndarray       # (lower, upper) of q[3:], ±∞ where the robot file states none
    structure: str                 # what a robot file with other parameters only keeps (_structure)


def _structure(manifest: Mapping) -> str:
    """The manifest's robot without its parameters' values: coordinates, quasi-velocities,
    actuators, parameter and base-parameter names, geometry, bodies, wheels and locked joints.
    The platform's mass-centre offset ``d_c`` is left out: a two-link robot file states it
    beside the platform's inertial, as a parameter (MODEL §1)."""
    tree = manifest.get("tree", {})
    return json.dumps({
        "coordinates": manifest["coordinates"], "quasi_velocities": manifest["quasi_velocities"]["choice"],
        "torques": manifest.get("torques"), "parameters": manifest["parameters"]["names"],
        "base_parameters": manifest.get("base_parameters", {}).get("names"),
        "geometry": {k: v for k, v in manifest.get("geometry", {}).items() if k != "d_c"},
        "tree": {k: tree.get(k) for k in ("bodies", "wheels", "locked")}}, sort_keys=True)


def _model(section: Section, folders: list[Path] | None, cache: dict, key: str = "robot_file") -> _Model:
    """The robot file named by the section's ``key`` (relative to the scenario) and its
    current generated model, found by name in ``folders`` and the model folders."""
    recorded = section.text(key)
    depends_on(folders)
    robot_file = (section.source.parent / recorded).resolve()
    if robot_file in cache:
        return cache[robot_file]
    kind = file_kind(robot_file)
    if kind is None:
        raise section.error(key, f"robot file {robot_file} does not exist")
    if kind != "a file":
        raise section.error(key, f"{robot_file} is {kind}, not a robot file")
    try:
        name = read_toml_file(robot_file, "robot file").get("name", robot_file.stem)
    except InputError as error:
        raise section.error(key, f"robot file {error}") from None
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise section.error(key, f"robot file {robot_file} has no valid name (got {str(name)[:80]!r}); "
                                 f"check it with `python -m modelgen generate {robot_file}`")
    try:
        folder = find_model(name, folders, robot_file)
        manifest = load_manifest(folder, robot_file)
    except InputError:
        raise section.error(key, f"no generated model for {robot_file}; run `python -m modelgen "
                                 f"generate {robot_file}` (it writes ./generated/{name})") from None
    except StaleModelError as error:
        raise section.error(key, str(error)) from None
    joints = manifest.get("tree", {}).get("joints", {})
    ranges = np.array([[joints.get(c, {}).get(bound, None) for c in manifest["coordinates"][3:]]
                       for bound in ("lower", "upper")], dtype=float)
    ranges = np.where(np.isnan(ranges), [[-np.inf], [np.inf]], ranges)
    cache[robot_file] = _Model(robot_file=robot_file, folder=folder.resolve(),
                               quasi_velocities=manifest["quasi_velocities"]["choice"],
                               coordinates=len(manifest["coordinates"]),
                               rates=len(manifest["quasi_velocities"]["zeta_dot"]),
                               planar_pose=f"{manifest['robot']}_J_e" in manifest["functions"],
                               joint_ranges=ranges, structure=_structure(manifest),
                               standard_names=list(manifest["parameters"]["names"]),
                               defaults=np.array(manifest["parameters"]["defaults"], dtype=float))
    return cache[robot_file]


def _inertials(section: Section, name: str, model: _Model, base: np.ndarray) -> np.ndarray:
    """``base`` with the bodies of the table ``section[name]`` (URDF-style inertials)."""
    if not section.has(name):
        return base
    table = section.raw(name)
    if not isinstance(table, Mapping):
        raise section.error(name, "expected a table of bodies")
    return standard_from_inertials(
        model.standard_names, base,
        {f"{section.dotted(name)}.{body}": inertial for body, inertial in table.items()}, section.source)


def _disturbance(entry: Section, model: _Model | None) -> Disturbance:
    """d(t) = bias + amplitude ∘ sin(ω t + ϕ) over the robot's n coordinates."""
    d = entry.section("disturbance")
    frequency, phase = d.attempt(d.number, "frequency"), d.attempt(d.number, "phase")
    depends_on(model)
    zeros = [0.0] * model.coordinates
    bias, amplitude = d.attempt(d.vector, "bias", model.coordinates, zeros), \
        d.attempt(d.vector, "amplitude", model.coordinates, zeros)
    depends_on(frequency, phase, bias, amplitude)
    return Disturbance(bias=bias, amplitude=amplitude, frequency=frequency, phase=phase)


def _merge(data: dict, overrides: Mapping) -> dict:
    merged = dict(data)
    for key, value in overrides.items():
        if isinstance(value, Mapping):
            base = merged.get(key, {})
            merged[key] = _merge(base if isinstance(base, Mapping) else {}, value)
        else:
            merged[key] = value
    return merged


def _grasp(entry: Section, index: int, grasps: dict[int, np.ndarray], task: TaskSpace | None) -> np.ndarray:
    """``grasp`` (of the task space's size), apart from the grasps of the robots before it."""
    depends_on(task)
    grasp = entry.vector("grasp", task.grasp_size)
    for j, other in grasps.items():
        distance = float(np.linalg.norm(grasp[:3] - other[:3]))
        if distance < MIN_GRASP_DISTANCE:
            raise entry.error("grasp", f"robots {j + 1} and {index + 1} grasp the object at the "
                                       f"same point (distance {distance:.3g} m)")
    return grasp


def _posture(entry: Section, model: _Model | None) -> np.ndarray | None:
    """The joints' preferred values q̄ (None: the middle of each joint's range where the
    closure starts, and the initial joints for the null space)."""
    depends_on(model)
    if not entry.has("posture"):
        return None
    posture = entry.vector("posture", model.coordinates - 3)
    lower, upper = model.joint_ranges
    outside = [i for i, v in enumerate(posture) if not lower[i] <= v <= upper[i]]
    if outside:
        i = outside[0]
        raise entry.error("posture", f"joint {i} at {posture[i]:g} is outside its range [{lower[i]:g}, "
                                     f"{upper[i]:g}] of the robot file")
    return posture


def _effort(entry: Section, model: _Model | None) -> np.ndarray | None:
    """The robot's torque limits over its URDF's (None: the URDF's)."""
    depends_on(model)
    return entry.vector("effort", model.rates, unbounded=True) if entry.has("effort") else None


def _pose(entry: Section, model: _Model | None, monitor: MonitorLimits | None
          ) -> tuple[np.ndarray | None, float | None, float | None]:
    """(q0, heading, pitch): the whole configuration, or the heading (and a paper robot's
    pitch) the grasp closes the chain from; a heading along X is singular for the paper's
    quasi-velocities."""
    depends_on(model)
    if entry.has("pitch") and not model.planar_pose:
        raise entry.error("pitch", f"{model.folder.name} is not a paper robot: its initial joints follow "
                                   "from its posture (give posture), or give q0")
    if entry.has("q0"):
        given = [name for name in ("heading", "pitch") if entry.has(name)]
        if given:
            raise entry.error(given[0], "give heading (and pitch) or q0, not both")
        depends_on(model)
        q0, heading, pitch = entry.vector("q0", model.coordinates), None, None
        angle = q0[2]
    else:
        heading = entry.number("heading")
        pitch = entry.number("pitch") if entry.has("pitch") else None
        q0, angle = None, heading
    depends_on(model, monitor)
    if model.quasi_velocities == "paper" and abs(np.sin(angle)) < monitor.min_abs_sin_heading:
        raise entry.error("q0" if q0 is not None else "heading",
                          f"heading {angle:g} puts the platform along the X axis (|sin θ| = "
                          f"{abs(np.sin(angle)):.3g} < {monitor.min_abs_sin_heading:g}), where the "
                          f"paper's quasi-velocities of {model.folder.name} are singular")
    return q0, heading, pitch


def _robot_inertials(entry: Section, top: Section, name: str, model: _Model | None,
                     base: _Model | None = None) -> np.ndarray:
    """The robot's standard parameters: those of ``base`` (default its model), with the
    scenario's and then its own ``name`` table of bodies."""
    depends_on(model)
    defaults = (base or model).defaults
    return _inertials(entry, name, model, _inertials(top, name, model, defaults))


def _nominal_model(entry: Section, top: Section, model: _Model | None, folders: list[Path] | None,
                   cache: dict) -> _Model | None:
    """The robot file of the robot's nominal parameters (``nominal_robot_file``: its own, or
    the scenario's for a robot of the scenario's robot file), refused unless it is the robot's
    with other parameters only; None: the robot's own robot file."""
    key = "nominal_robot_file"
    section = entry if entry.has(key) else top if top.has(key) and not entry.has("robot_file") else None
    if section is None:
        return None
    depends_on(model)
    nominal = _model(section, folders, cache, key)
    if nominal.structure != model.structure:
        raise section.error(key, f"{nominal.robot_file} is not {model.robot_file} with other parameters: "
                                 "their generated models differ in more than the parameters' values (joints, "
                                 "bodies, geometry or parameters)")
    return nominal


def _entries(top: Section, folders: list[Path] | None
             ) -> list[tuple[Section | None, _Model | None, _Model | None]]:
    """Each ``[[robot]]`` table, its model (``robot_file``, default the scenario's) and the
    model of its nominal parameters (:func:`_nominal_model`)."""
    entries = top.attempt(top.tables, "robot", 2, "expected at least two [[robot]] tables (robots carrying "
                                                  "the object)")
    if entries is None and not top.has("robot"):
        top.attempt(top.text, "robot_file")      # needed as much: say so now
    depends_on(entries)
    cache: dict = {}
    found = []
    for entry in entries:
        model = None if entry is None else entry.attempt(_model, entry if entry.has("robot_file") else top,
                                                         folders, cache)
        nominal = None if entry is None else entry.attempt(_nominal_model, entry, top, model, folders, cache)
        found.append((entry, model, nominal))
    return found


def _task(obj: Section | None, entries: list | None) -> TaskSpace:
    """The object's task space: given, or the paper's (planar4) when the first robot has the
    paper's 4-D gripper pose, else spatial6."""
    depends_on(obj)
    if obj.has("task"):
        return TASK_SPACES[obj.choice("task")]
    depends_on(entries)
    model = entries[0][1]
    depends_on(model)
    return PLANAR4 if model.planar_pose else TASK_SPACES["spatial6"]


def _robots(top: Section, entries: list | None, monitor: MonitorLimits | None, task: TaskSpace | None
            ) -> list[tuple[ControlledRobot, PlantRobot]]:
    """Each ``[[robot]]`` table: its grasp, posture and nominal inertials for the controller;
    initial pose, disturbance, torque limits and true inertials for the plant (shared tables
    first)."""
    depends_on(entries)
    grasps: dict[int, np.ndarray] = {}
    nominals: dict[int, tuple[Path, np.ndarray]] = {}
    robots = []
    for i, (entry, model, nominal_model) in enumerate(entries):
        if entry is None:
            robots.append(None)
            continue
        grasp = entry.attempt(_grasp, entry, i, grasps, task)
        if grasp is not None:
            grasps[i] = grasp
        pose = entry.attempt(_pose, entry, model, monitor)
        posture = entry.attempt(_posture, entry, model)
        effort = entry.attempt(_effort, entry, model)
        true = entry.attempt(_robot_inertials, entry, top, "true_inertials", model)
        nominal = entry.attempt(_robot_inertials, entry, top, "nominal_inertials", model, nominal_model)
        for j, (folder, other) in nominals.items():
            if model is not None and nominal is not None and folder == model.folder and \
                    not np.array_equal(other, nominal):
                entry.problems.add(entry.error("nominal_inertials", f"robots {j + 1} and {i + 1} are the "
                                                                    "same model and share one parameter "
                                                                    "estimate: their nominal inertials "
                                                                    "must agree"))
                nominal = None
                break
        if nominal is not None:
            nominals[i] = (model.folder, nominal)
        disturbance = entry.attempt(_disturbance, entry, model)
        if any(value is None for value in (grasp, model, pose, true, nominal, disturbance)) or \
                (entry.has("posture") and posture is None) or (entry.has("effort") and effort is None):
            robots.append(None)
            continue
        q0, heading, pitch = pose
        robots.append((ControlledRobot(model=model.folder, grasp=grasp, nominal_parameters=nominal,
                                       robot_file=model.robot_file, posture=posture),
                       PlantRobot(true_parameters=true, disturbance=disturbance, heading=heading,
                                  pitch=pitch, q0=q0, key=entry.path, effort=effort)))
    depends_on(*robots)
    return robots


def read_toml(source: Path, what: str) -> dict:
    """The TOML file ``source`` (a ``what`` file) as a table; any failure to read or parse
    it — not a regular file, too large or too deep, not UTF-8 or not TOML — is an
    :class:`InputError` naming the file (:mod:`coopctl.model_format.input_file`)."""
    return read_toml_file(source, f"{what} file")


def results_name(top: Section) -> str:
    """A file's ``name`` (default: the file name), which names its results folder: a safe
    identifier, so that ``results/<name>/`` stays inside ``results/``."""
    name = top.text("name", top.source.stem)
    if not NAME_PATTERN.fullmatch(name):
        raise top.error("name", f"expected a lower-case identifier of at most 64 characters "
                                f"([a-z][a-z0-9_]*: it names the results folder), got {name[:80]!r}"
                        + ("" if top.has("name") else " (the file name; give a name key)"))
    return name


def _model_folders(top: Section) -> list[Path]:
    models = top.raw("models")
    if isinstance(models, str):
        models = [models]
    if not isinstance(models, list) or not all(isinstance(m, str) for m in models):
        raise top.error("models", f"expected a folder or a list of folders, got {models!r}")
    return [(top.source.parent / m).resolve() for m in models]


def _dt(top: Section) -> float:
    dt = top.number("dt")
    if dt < MIN_DT:
        raise top.error("dt", f"step {dt:g} s is below {MIN_DT:g} s: nothing in this model "
                              "needs a finer step, and the run would never end")
    return dt


def _timing(top: Section) -> tuple[float, float]:
    """(duration, dt): a whole number of steps."""
    duration, dt = top.attempt(top.number, "duration"), top.attempt(_dt, top)
    depends_on(duration, dt)
    if dt > duration:
        raise top.error("dt", f"step {dt} is longer than the run ({duration} s)")
    steps = duration / dt
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise top.error("duration", f"{duration} s is not a whole number of steps of dt = {dt} s "
                                    f"({steps:.6g} steps); the run would end at another time")
    return duration, dt


def _tilt(section: Section, task: TaskSpace | None) -> tuple[float, float, float, float]:
    """A spatial6 object's desired tilt (offset, amplitude, frequency, phase); none for planar4."""
    tilt = section.section("tilt")
    values = tuple(tilt.attempt(tilt.number, name) for name in ("offset", "amplitude", "frequency", "phase"))
    depends_on(task, *values)
    if not task.spatial and any(values):
        raise section.error("tilt", "a planar4 object is held level: its tilt is not a coordinate (use "
                                    "[object] task = \"spatial6\")")
    return values


def _desired(top: Section, task: TaskSpace | None) -> DesiredMotion:
    section = top.section("desired")
    family = section.attempt(section.select)
    x0 = section.attempt(section.vector, "x0", 4)
    tilt = section.attempt(_tilt, section, task)
    start = section.attempt(section.number, "start")
    depends_on(family)
    params = {key.name: section.attempt(section.vector, key.name, int(key.shape)) if key.kind == NUMBERS
              else section.attempt(section.number, key.name)
              for key in section.table.variant_keys(family)}
    depends_on(x0, tilt, start, *params.values())
    return DesiredMotion(family, {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in params.items()},
                         tuple(x0), tilt, start)


def _initial(top: Section, desired: DesiredMotion | None, task: TaskSpace | None) -> tuple[np.ndarray, np.ndarray]:
    """The object's initial pose (default the desired pose at t = 0: x_od(0), with the tilt's
    orientation for spatial6) and velocity (a unit quaternion, for spatial6)."""
    initial = top.section("initial")
    depends_on(task)
    xdot_o = initial.attempt(initial.vector, "xdot_o", task.size, [0.0] * task.size)
    if initial.has("x_o"):
        x_o = initial.attempt(initial.vector, "x_o", task.pose_size)
        if x_o is not None and task.spatial and abs(np.linalg.norm(x_o[3:]) - 1) > 1e-9:
            raise initial.error("x_o", f"its quaternion must have unit length, got |q| = {np.linalg.norm(x_o[3:]):.12g}")
    else:
        depends_on(desired)
        x_o = desired.initial_pose(task.spatial)
    depends_on(x_o, xdot_o)
    return x_o, xdot_o


def _inertia(obj: Section, name: str, task: TaskSpace) -> tuple[float, ...]:
    """An inertia as the task space's parameters: I_zz (planar4), or the tensor's 6 entries
    [Ixx, Ixy, Ixz, Iyy, Iyz, Izz] from a number (× I), 3 principal moments or the 6 entries,
    positive semi-definite with the triangle inequality (spatial6)."""
    value = obj.raw(name)
    if not task.spatial:
        return (obj.number(name),)
    entries = [value] if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    if not isinstance(entries, list) or len(entries) not in (1, 3, 6):
        raise obj.error(name, f"expected a number, the 3 principal moments or the 6 entries [Ixx, Ixy, Ixz, Iyy, "
                              f"Iyz, Izz], got {value!r}")
    values = obj.vector(name, len(entries), entries)
    if len(values) == 1:
        values = np.array([values[0], 0, 0, values[0], 0, values[0]])
    elif len(values) == 3:
        values = np.array([values[0], 0, 0, values[1], 0, values[2]])
    tensor = np.array([[values[0], values[1], values[2]], [values[1], values[3], values[4]],
                       [values[2], values[4], values[5]]])
    moments = np.linalg.eigvalsh(tensor)
    scale = max(1.0, float(np.abs(moments).max()))
    if moments.min() < -1e-12 * scale or 2 * moments.max() > moments.sum() + 1e-12 * scale:
        raise obj.error(name, f"not the inertia of a body: principal moments {np.round(moments, 9).tolist()} must "
                              "be non-negative and each at most the sum of the other two")
    return tuple(float(v) for v in values)


def _schedule(obj: Section, timing: tuple[float, float] | None, task: TaskSpace | None) -> ObjectSchedule:
    """The true (m_o, inertia): constant, or cycling on ``schedule`` switches at step
    boundaries (a planar4 object's)."""
    depends_on(task)
    if not obj.has("schedule"):
        mass, inertia = obj.attempt(obj.number, "mass"), obj.attempt(_inertia, obj, "inertia", task)
        depends_on(mass, inertia, timing)
        return ObjectSchedule(timing[0] + timing[1], ((mass, *inertia),))
    if task.spatial:
        raise obj.error("schedule", "a schedule switches a planar4 object's mass and I_zz; give a spatial6 "
                                    "object's mass and inertia")
    if obj.has("mass") or obj.has("inertia"):
        raise obj.error("schedule", "give either mass and inertia or a schedule, not both")
    sched = obj.section("schedule")
    period = sched.attempt(sched.number, "period")
    masses, inertias = sched.attempt(sched.vector, "mass", None), sched.attempt(sched.vector, "inertia", None)
    if masses is not None and inertias is not None and (len(masses) != len(inertias) or len(masses) == 0):
        sched.problems.add(sched.error("inertia", "mass and inertia must list the same number of values"))
        masses = None
    depends_on(period, timing)
    period_steps = period / timing[1]
    if abs(period_steps - round(period_steps)) > 1e-9 * period_steps:
        raise sched.error("period", f"switch times must fall on step boundaries: period "
                                    f"{period} is not a multiple of dt = {timing[1]}")
    depends_on(masses, inertias)
    return ObjectSchedule(period, tuple(zip(masses.tolist(), inertias.tolist())))


def _object(obj: Section | None, timing: tuple[float, float] | None, task: TaskSpace | None
            ) -> tuple[np.ndarray, ObjectSchedule]:
    """The controller's nominal object parameters and the plant's true schedule."""
    depends_on(obj, task)
    mass, inertia = obj.attempt(obj.number, "nominal_mass"), obj.attempt(_inertia, obj, "nominal_inertia", task)
    schedule = obj.attempt(_schedule, obj, timing, task)
    depends_on(mass, inertia, schedule)
    return np.array([mass, *inertia]), schedule


def _plant(top: Section) -> float:
    """The wheels' friction coefficient (``[plant] wheel_friction``)."""
    plant = top.section("plant")
    return plant.attempt(plant.number, "wheel_friction")


def _monitor(top: Section) -> MonitorLimits:
    mon = top.section("monitor")
    limits = {key.name: mon.attempt(mon.number, key.name) for key in mon.table.keys}
    depends_on(*limits.values())
    return MonitorLimits(**limits)


def _force_law(ctrl: Section, n_lambda: int | None) -> ForceLaw:
    """``force_law`` and the keys of its variant (refused with the other law)."""
    law = ctrl.select()
    if law == "paper":
        return ForceLaw()
    values = {name: ctrl.attempt(ctrl.number, name)
              for name in ("estimator_weight", "estimator_prior", "estimator_filter", "estimator_time")}
    estimator = ctrl.attempt(ctrl.boolean, "force_estimator")
    depends_on(n_lambda)
    K_fi, K_fp = ctrl.attempt(ctrl.gain, "K_fi", n_lambda), ctrl.attempt(ctrl.gain, "K_fp", n_lambda)
    depends_on(estimator, K_fi, K_fp, *values.values())
    return ForceLaw(law=law, K_fi=K_fi, K_fp=K_fp, estimator=estimator, **values)


def _kappa(ctrl: Section, force_law: ForceLaw | None, m: int | None, task: TaskSpace | None) -> str:
    depends_on(force_law)
    kappa = ctrl.choice("kappa", default="model" if force_law.law == "integral" else "paper")
    if force_law.law == "integral" and kappa != "model":
        raise ctrl.error("kappa", 'force_law = "integral" carries the internal force the motion causes '
                                  'by the κ "model" feed-forward; use kappa = "model" (its default)')
    depends_on(m, task)
    if kappa == "paper" and (m != 2 or task.spatial):
        raise ctrl.error("kappa", f"the paper's κ-term adds an acceleration ({task.size} entries) to a force "
                                  f"({task.size * (m - 1)} entries for {m} robots): it only fits a planar4 "
                                  "object and m = 2; use \"off\" or \"model\"")
    return kappa


def _gamma(ctrl: Section) -> float | np.ndarray:
    """Γ: a number (× I) or one gain per parameter of the coupled base set."""
    if isinstance(ctrl.raw("Gamma"), list):
        return ctrl.vector("Gamma", None)
    return ctrl.number("Gamma")


def _force_gain(ctrl: Section, n_lambda: int | None, force_law: ForceLaw | None) -> np.ndarray:
    """K_f, within what the compiled force loop (I + K_f)⁻¹ solves accurately; the integral
    law, which does not use it, may leave it out (0)."""
    depends_on(n_lambda, force_law)
    if force_law.law == "integral" and not ctrl.has("K_f"):
        return np.zeros((n_lambda, n_lambda))
    K_f = ctrl.gain("K_f", n_lambda)
    loop = np.eye(n_lambda) + K_f
    if np.abs(K_f).max() > MAX_FORCE_GAIN or np.linalg.cond(loop) > MAX_FORCE_GAIN:
        raise ctrl.error("K_f", f"the force loop (I + K_f)⁻¹ cannot be solved accurately: largest "
                                f"gain {np.abs(K_f).max():.3g}, cond(I + K_f) = {np.linalg.cond(loop):.3g} "
                                f"(both must stay below {MAX_FORCE_GAIN:g})")
    return K_f


def _lambda_Id(ctrl: Section, n_lambda: int | None) -> np.ndarray:
    depends_on(n_lambda)
    return ctrl.vector("lambda_Id", n_lambda)


def _controller(top: Section, m: int | None, task: TaskSpace | None
                ) -> tuple[bool, ForceLaw, str, Gains, Redundancy]:
    """``[controller]``: adaptive, the force law, κ, the gains and the null-space law, for m
    robots in the task space."""
    ctrl = top.section("controller")
    depends_on(task)
    n = task.size
    n_lambda = None if m is None else n * (m - 1)
    adaptive = ctrl.attempt(ctrl.boolean, "adaptive")
    force_law = ctrl.attempt(_force_law, ctrl, n_lambda)
    kappa = ctrl.attempt(_kappa, ctrl, force_law, m, task)
    gamma = ctrl.attempt(_gamma, ctrl)
    K_p, K_o = ctrl.attempt(ctrl.gain, "K_p", n), ctrl.attempt(ctrl.gain, "K_o", n)
    K_f = ctrl.attempt(_force_gain, ctrl, n_lambda, force_law)
    lambda_Id = ctrl.attempt(_lambda_Id, ctrl, n_lambda)
    null = {name: ctrl.attempt(ctrl.number, name) for name in ("null_gain", "posture_gain", "limit_weight")}
    depends_on(adaptive, force_law, kappa, gamma, K_p, K_o, K_f, lambda_Id, *null.values())
    return (adaptive, force_law, kappa, Gains(K_p=K_p, K_o=K_o, K_f=K_f, Gamma=gamma, lambda_Id=lambda_Id),
            Redundancy(**null))


def _window(top: Section, timing: tuple[float, float] | None) -> tuple[float, float]:
    """The metrics window, inside the run. One from the file that a shorter ``--duration``
    leaves becomes the run's second half, with a notice; any other is refused."""
    metrics = top.section("metrics")
    depends_on(timing)
    duration = timing[0]
    half = (duration / 2, duration)
    window = tuple(metrics.vector("window", 2, list(half)).tolist())
    if not 0 <= window[0] < window[1]:
        raise metrics.error("window", f"expected 0 ≤ start < end, got {list(window)}")
    if window[0] < duration and window[1] <= duration + WINDOW_SLACK:
        return window
    shown = f"[{window[0]:g}, {window[1]:g}] s"
    if "duration" in top.origins and "metrics.window" not in top.origins:
        notice(f"{top.source}: [metrics.window] {shown} does not fit the run of {duration:g} s "
               f"({top.origins['duration']}); the metrics window is its second half, "
               f"[{half[0]:g}, {half[1]:g}] s")
        return half
    where = f" (set by {top.origins['duration']})" if "duration" in top.origins else ""
    when = "starts" if window[0] >= duration else "ends"
    raise metrics.error("window", f"the window {shown} {when} after the run ends at {duration:g} s{where}: "
                                  "choose a window inside the run"
                                  + (" with --window START END" if top.origins else ""))


def load_scenario(name_or_path: str | Path, overrides: Mapping | None = None,
                  origins: Mapping[str, str] | None = None) -> Scenario:
    """Read and validate a scenario into plain data; ``overrides`` (nested like the file,
    e.g. ``{"dt": 0.002, "controller": {"adaptive": False}}``) replace its values before
    validation, and ``origins`` names the command-line option each override came from (by
    dotted key). Reads the robot files and their models' manifests; compiles nothing. A file
    with errors is refused with all of them (:class:`~coopctl.model_format.errors.InputErrors`)."""
    source = find_scenario(name_or_path)
    written = read_toml(source, "scenario")
    if written and not set(written) & (set(SCENARIO.names()) - {"name", "description"}):
        raise InputError(source, None, "not a scenario file: it has none of a scenario's keys (duration, "
                                       "desired, object, robot, controller, …); a robot file is checked "
                                       "by `python -m modelgen generate FILE`")
    data = _merge(written, overrides or {})
    with collected() as problems:
        top = Section(data, source, "", SCENARIO, problems, origins)
        name = top.attempt(results_name, top)
        description = top.attempt(top.text, "description")
        folders = top.attempt(_model_folders, top)
        timing = top.attempt(_timing, top)
        entries = top.attempt(_entries, top, folders)
        obj_section = top.attempt(top.section, "object")
        task = top.attempt(_task, obj_section, entries)
        desired = top.attempt(_desired, top, task)
        initial = top.attempt(_initial, top, desired, task)
        obj = top.attempt(_object, obj_section, timing, task)
        monitor = top.attempt(_monitor, top)
        wheel_friction = top.attempt(_plant, top)
        robots = top.attempt(_robots, top, entries, monitor, task)
        listed = top.raw("robot", [])
        m = len(listed) if isinstance(listed, list) and len(listed) >= 2 else None
        control = top.attempt(_controller, top, m, task)
        window = top.attempt(_window, top, timing)
        depends_on(name, description, timing, desired, initial, obj, monitor, wheel_friction, robots, control,
                   window)
    (duration, dt), (x_o0, xdot_o0), (nominal_object, schedule) = timing, initial, obj
    adaptive, force_law, kappa, gains, redundancy = control
    LOG.debug("read scenario %s from %s: %d robots, %g s at dt = %g s", name, source, len(robots), duration, dt)
    controller = ControllerDescription(
        robots=tuple(c for c, _ in robots), object_nominal=nominal_object, gains=gains, desired=desired,
        dt=dt, adaptive=adaptive, kappa=kappa, force_law=force_law, task=task.name, redundancy=redundancy,
        source=source)
    plant = PlantDescription(robots=tuple(p for _, p in robots), object_true=schedule, x_o0=x_o0,
                             xdot_o0=xdot_o0, wheel_friction=wheel_friction)
    return Scenario(name=name, controller=controller, plant=plant, duration=duration, window=window,
                    monitor=monitor, source=source, description=description)
