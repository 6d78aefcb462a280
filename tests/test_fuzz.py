"""Property-based fuzzing of robot and scenario files: random mutations of every key (types,
signs, NaN and infinities, huge and tiny values, missing and extra keys, wrong shapes) end
with exit 0, 2 or 3 — never an exception — and change no file outside the output folder.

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
