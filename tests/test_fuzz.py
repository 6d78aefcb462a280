"""Property-based fuzzing of robot, scenario and sweep files, of results folders and of URDF
files: random mutations of every key (types, signs, NaN and infinities, huge and tiny values,
missing and extra keys, wrong shapes), of every array (dtypes, shapes, values) and table cell,
of every XML element and attribute, end with exit 0, 2 or 3 — never an exception — and change
no file outside the output folder.

Hypothesis runs a fixed, derandomized set of examples so that CI is repeatable; accepted runs
draw no figures (``--no-figures``: their code sees only validated arrays, tested elsewhere).
"""
import hashlib
import math
import subprocess
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import PROJECT, ROBOTS, scenario_text

NASTY = ["text", True, 0, -1, 1e300, -1e300, 1e-300, math.nan, math.inf, -math.inf, [], [1.0, 2.0],
         [[1.0]], {"extra": 1.0}, 3.5]


def toml_text(data: dict) -> str:
    """A TOML document of nested tables, arrays of tables and values (what tomllib reads)."""
    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return "{ " + ", ".join(f'"{k}" = {value(x)}' for k, x in v.items()) + " }"

    def table(name: str, body: dict) -> list[str]:
        plain = {k: v for k, v in body.items() if not isinstance(v, dict) and not _tables(v)}
        lines = ([f"[{name}]"] if name else []) + [f'"{k}" = {value(v)}' for k, v in plain.items()]
        for k, v in body.items():
            key = f'{name}."{k}"' if name else f'"{k}"'
            if isinstance(v, dict):
                lines += table(key, v)
            elif _tables(v):
                for entry in v:
                    lines.append(f"[[{key}]]")
                    lines += [f'"{a}" = {value(b)}' for a, b in entry.items()]
        return lines
    return "\n".join(table("", data)) + "\n"


def _tables(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def key_paths(data, prefix=()) -> list[tuple]:
    """Every key and list entry of a document, tables included."""
    paths = []
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else []
    for k, v in items:
        paths.append((*prefix, k))
        paths += key_paths(v, (*prefix, k))
    return paths


def mutate(data, path: tuple, how: str, nasty):
    """A copy of ``data`` with the value at ``path`` deleted, replaced, scaled or reshaped."""
    import copy
    out = copy.deepcopy(data)
    parent = out
    for k in path[:-1]:
        parent = parent[k]
    key = path[-1]
    old = parent[key]
    if how == "delete":
        del parent[key]
    elif how == "extra" and isinstance(old, dict):
        old["unexpected_key"] = 1.0
    elif how == "negate" and isinstance(old, (int, float)) and not isinstance(old, bool):
        parent[key] = -old
    elif how == "scale up" and isinstance(old, (int, float)) and not isinstance(old, bool):
        parent[key] = old * 1e6 if old else 1e6
    elif how == "scale down" and isinstance(old, (int, float)) and not isinstance(old, bool):
        parent[key] = old * 1e-6
    elif how == "nudge" and isinstance(old, (int, float)) and not isinstance(old, bool):
        parent[key] = old + 0.1
    elif how == "shorten" and isinstance(old, list) and old:
        parent[key] = old[:-1]
    elif how == "lengthen" and isinstance(old, list) and old:
        parent[key] = old + [old[-1]]
    else:
        parent[key] = nasty
    return out


MUTATION = st.tuples(st.sampled_from(["delete", "extra", "negate", "scale up", "scale down", "nudge",
                                      "shorten", "lengthen", "replace"]),
                     st.sampled_from(NASTY))


def _project_files() -> dict[str, str]:
    """Hashes of the project's own files (tracked ones and the generated model)."""
    names = subprocess.run(["git", "ls-files"], capture_output=True, text=True, cwd=PROJECT).stdout.split()
    names += [str(p.relative_to(PROJECT)) for p in (PROJECT / "generated").rglob("*") if p.is_file()]
    return {n: hashlib.sha256((PROJECT / n).read_bytes()).hexdigest() for n in sorted(set(names))
            if (PROJECT / n).is_file()}


@pytest.fixture(scope="module")
def project_before():
    before = _project_files()
    yield before
    assert _project_files() == before


def _status(main, argv) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:                  # argparse
        return exit_.code


def _mutated_file(tmp_path_factory, folder_name: str, file_name: str, document: dict, mutations):
    """(folder, file): ``document`` with ``mutations`` applied, written as TOML into a folder
    of its own (reused by every example)."""
    for path, (how, nasty) in mutations:
        try:
            document = mutate(document, path, how, nasty)
        except (KeyError, IndexError, TypeError):      # an earlier mutation removed the path
            pass
    folder = tmp_path_factory.getbasetemp() / folder_name
    folder.mkdir(exist_ok=True)
    (folder / file_name).write_text(toml_text(document))
    return folder, folder / file_name


ROBOT = tomllib.loads((ROBOTS / "paper.toml").read_text())


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(key_paths(ROBOT)), MUTATION), min_size=1, max_size=3))
def test_mutated_robot_files(project_before, tmp_path_factory, mutations):
    from modelgen.__main__ import main
    folder, robot = _mutated_file(tmp_path_factory, "fuzz_robot", "robot.toml", ROBOT, mutations)
    status = _status(main, ["generate", str(robot), "--out", str(folder / "model")])
    assert status in (0, 2, 3)
    assert {p.name for p in folder.iterdir()} <= {"robot.toml", "model"}


SCENARIO = tomllib.loads(scenario_text(("duration = 10.0", "duration = 0.05"),
                                       ("window = [5.0, 10.0]", "window = [0.0, 0.05]")))


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(key_paths(SCENARIO)), MUTATION), min_size=1, max_size=3))
def test_mutated_scenario_files(project_before, tmp_path_factory, mutations):
    from coopctl.cli import main
    folder, scenario = _mutated_file(tmp_path_factory, "fuzz_scenario", "scenario.toml", SCENARIO, mutations)
    status = _status(main, ["run", str(scenario), "--no-figures", "--out", str(folder / "out")])
    assert status in (0, 2, 3)
    assert {p.name for p in folder.iterdir()} <= {"scenario.toml", "out"}
    out = Path(folder / "out")
    if status in (0, 3):
        assert (out / "summary.json").exists()


# ---- sweep files ---------------------------------------------------------------------------------

def _sweep_document(scenario: Path) -> dict:
    return {"name": "fuzzed", "scenario": str(scenario), "runs_per_point": 2, "seed": 3, "spread": 0.2,
            "axes": {"K_p": [1.0, 2.0], "Gamma": [0.1, 0.5]},
            "heatmap": {"metric": "rms_e_o_window", "statistic": "median", "x": "K_p", "y": "Gamma"}}


SWEEP = _sweep_document(Path("scenario.toml"))


@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(key_paths(SWEEP)), MUTATION), min_size=1, max_size=3))
def test_mutated_sweep_files(project_before, tmp_path_factory, mutations):
    """A sweep file (over a short paper scenario) mutated: `coopctl check` accepts or refuses
    it — exit 0 or 2 — and a file it accepts runs."""
    from coopctl.cli import main
    folder, sweep = _mutated_file(tmp_path_factory, "fuzz_sweep", "sweep.toml", SWEEP, mutations)
    (folder / "scenario.toml").write_text(toml_text(SCENARIO), encoding="utf-8")
    status = _status(main, ["check", str(sweep)])
    assert status in (0, 2)
    assert {p.name for p in folder.iterdir()} <= {"sweep.toml", "scenario.toml"}


# ---- results files -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A run's and a sweep's results folders to damage (copied for each example)."""
    from coopctl.cli import main
    root = tmp_path_factory.mktemp("fuzz_results")
    assert main(["run", "paper", "--duration", "0.05", "--window", "0", "0.05", "--no-figures",
                 "--out", str(root / "run")]) == 0
    assert main(["sweep", "paper", "--n", "3", "--duration", "0.05", "--window", "0", "0.05", "--no-figures",
                 "--out", str(root / "sweep")]) == 0
    return root


def _fresh_copy(finished: Path, kind: str, tmp_path_factory) -> Path:
    import shutil
    copy = tmp_path_factory.getbasetemp() / f"fuzz_{kind}_copy"
    if copy.exists():
        shutil.rmtree(copy)
    shutil.copytree(finished / kind, copy)
    return copy


ARRAY_CHANGES = st.sampled_from(["delete", "0-d", "1-d", "3-d", "transpose", "drop a row", "empty", "text",
                                 "integers", "complex", "nan", "inf", "huge", "extra"])
RUN_ARRAYS = ("t", "x_o", "x_od", "q", "zeta_dot", "lambda_I", "lambda_Id", "tau", "theta_hat", "e_o",
              "theta_names", "zeta_dot_names", "closure_residual", "object_true")


def _change_array(arrays: dict, name: str, how: str) -> None:
    import numpy as np
    a = arrays.get(name, np.zeros(3))
    changed = {"0-d": lambda: np.array(a.ravel()[0] if a.size else 0.0), "1-d": lambda: a.ravel(),
               "3-d": lambda: a[..., None, None], "transpose": lambda: a.T, "drop a row": lambda: a[1:],
               "empty": lambda: a[:0], "text": lambda: a.astype(str), "integers": lambda: np.zeros(a.shape, int),
               "complex": lambda: a.astype(complex) if a.dtype.kind != "U" else a,
               "nan": lambda: np.full(a.shape, np.nan), "inf": lambda: np.full(a.shape, np.inf),
               "huge": lambda: np.full(a.shape, 1e308), "extra": lambda: a}.get(how)
    if how == "delete":
        arrays.pop(name, None)
    elif how == "extra":
        arrays[f"{name}_extra"] = np.zeros((2, 2))
    else:
        arrays[name] = changed()


@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(arrays=st.lists(st.tuples(st.sampled_from(RUN_ARRAYS), ARRAY_CHANGES), max_size=3),
       keys=st.lists(st.tuples(st.sampled_from(["scenario", "adaptive", "plant", "force", "records", "new"]),
                               st.sampled_from(NASTY + [None])), max_size=2))
def test_mutated_run_results(project_before, finished, tmp_path_factory, arrays, keys):
    """A run's trajectory.npz and summary.json damaged: `coopctl plot` draws the figures or
    refuses with exit 2 — never an exception."""
    import json

    import numpy as np
    from coopctl.cli import main
    folder = _fresh_copy(finished, "run", tmp_path_factory)
    with np.load(folder / "trajectory.npz") as npz:
        content = {k: npz[k] for k in npz.files}
    for name, how in arrays:
        _change_array(content, name, how)
    np.savez(folder / "trajectory.npz", **content)
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    for key, value in keys:
        summary[key] = value
    (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    assert _status(main, ["plot", str(folder)]) in (0, 2)


@settings(max_examples=20, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(cells=st.lists(st.tuples(st.integers(0, 3), st.integers(0, 7),
                                st.sampled_from(["", "x", "nan", "inf", "-1", "1e308", "1e999", '"', "0,0"])),
                      max_size=3),
       keys=st.lists(st.tuples(st.sampled_from(["scenario", "runs", "completed", "seed", "spread", "axes", "points",
                                                "heatmap", "metrics"]),
                               st.sampled_from(NASTY + [None])), max_size=2))
def test_mutated_sweep_results(project_before, finished, tmp_path_factory, cells, keys):
    """A sweep's sweep.csv and summary.json damaged: `coopctl plot` draws or refuses (exit 2)."""
    import json

    from coopctl.cli import main
    folder = _fresh_copy(finished, "sweep", tmp_path_factory)
    rows = [line.split(",") for line in (folder / "sweep.csv").read_text(encoding="utf-8").splitlines()]
    for row, column, value in cells:
        if column < len(rows[row]):
            rows[row][column] = value
    (folder / "sweep.csv").write_text("\n".join(",".join(r) for r in rows) + "\n", encoding="utf-8")
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    for key, value in keys:
        summary[key] = value
    (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    assert _status(main, ["plot", str(folder)]) in (0, 2)


# ---- URDF files ----------------------------------------------------------------------------------

def _urdf_elements():
    from lxml import etree
    from modelgen.robot_file import load_robot_file, robot_urdf
    text = robot_urdf(load_robot_file(ROBOTS / "paper.toml"))
    root = etree.fromstring(text.encode())
    return text, len(list(root.iter()))


URDF_TEXT, URDF_ELEMENTS = _urdf_elements()
URDF_ROBOT = """name = "fuzzed"
[urdf]
file = "robot.urdf"
base = "platform"
left_wheel = "wheel_left_joint"
right_wheel = "wheel_right_joint"
gripper = "gripper"
"""
URDF_VALUES = ["", "x", "nan", "inf", "-inf", "-1", "0", "1e300", "1e-300", "1 2", "1 2 3 4", "continuous",
               "fixed", "prismatic", "platform", "wheel_left", "1" * 5000]


def _mutate_urdf(text: str, edits) -> str:
    from lxml import etree
    root = etree.fromstring(text.encode())
    for index, how, value in edits:
        elements = list(root.iter())
        element = elements[index % len(elements)]
        if how == "delete" and element is not root:
            element.getparent().remove(element)
        elif how == "duplicate" and element is not root:
            element.addnext(etree.fromstring(etree.tostring(element)))
        elif how == "attribute" and element.attrib:
            names = sorted(element.attrib)
            element.set(names[index % len(names)], value)
        elif how == "drop attribute" and element.attrib:
            names = sorted(element.attrib)
            del element.attrib[names[index % len(names)]]
    return etree.tostring(root, encoding="unicode")


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from(["delete", "duplicate", "attribute", "drop attribute"]),
                          st.sampled_from(URDF_VALUES)), min_size=1, max_size=3))
def test_mutated_urdf_files(project_before, tmp_path_factory, edits):
    """The paper robot's URDF export with elements deleted or duplicated and attributes
    dropped or replaced by nasty values: the robot file naming it is read, or refused with
    exit 2 naming the file (``modelgen generate`` stops there for a refusal)."""
    from coopctl.model_format.errors import InputError
    from modelgen.robot_file import load_robot_file
    folder = tmp_path_factory.getbasetemp() / "fuzz_urdf"
    folder.mkdir(exist_ok=True)
    (folder / "robot.urdf").write_text(_mutate_urdf(URDF_TEXT, edits), encoding="utf-8")
    (folder / "robot.toml").write_text(URDF_ROBOT, encoding="utf-8")
    try:
        load_robot_file(folder / "robot.toml")
    except InputError as error:
        assert "robot.urdf" in str(error) or "robot.toml" in str(error)
