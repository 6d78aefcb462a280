"""Generated code is reproducible and a stale model is refused (DEVELOPERS.md, issue 2)."""
import json

import numpy as np
import pytest

from conftest import PROJECT, ROBOTS, generate
from coopctl.errors import StaleModelError
from coopctl.kernels import RobotKernels

COMMITTED = PROJECT / "generated" / "paper"


def test_regeneration_reproduces_the_committed_files(tmp_path):
    result = generate(ROBOTS / "paper.toml", tmp_path)
    assert result.returncode == 0, result.stderr
    committed = sorted(p.name for p in COMMITTED.iterdir() if p.suffix != ".so")
    fresh = sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".so")
    assert committed == fresh
    for name in committed:
        assert (tmp_path / name).read_bytes() == (COMMITTED / name).read_bytes(), name


def test_manifest_describes_every_function():
    manifest = json.loads((COMMITTED / "manifest.json").read_text())
    for name, f in manifest["functions"].items():
        assert f["n_instructions"] > 0
        assert all(len(io["shape"]) == 2 for io in f["inputs"] + f["outputs"])
    assert manifest["library"]["compiler"] and manifest["library"]["flags"]
    assert len(manifest["parameters"]["names"]) == len(manifest["parameters"]["defaults"]) == 33
    assert set(manifest["base_parameters"]["definitions"]) == set(manifest["base_parameters"]["names"])


@pytest.fixture
def private_model(tmp_path):
    robot_file = tmp_path / "mine.toml"
    robot_file.write_text((ROBOTS / "paper.toml").read_text().replace('name = "paper"', 'name = "mine"'))
    out = tmp_path / "model"
    assert generate(robot_file, out).returncode == 0
    return robot_file, out


def test_changed_robot_file_is_refused(private_model):
    robot_file, out = private_model
    RobotKernels(out)
    robot_file.write_text(robot_file.read_text().replace("mass = 6.0", "mass = 7.0"))
    with pytest.raises(StaleModelError, match="make generate") as error:
        RobotKernels(out)
    assert "robot file" in str(error.value)


def test_edited_generated_code_is_refused(private_model):
    _, out = private_model
    source = out / "mine_kernels.c"
    source.write_text(source.read_text() + "\n/* edited */\n")
    with pytest.raises(StaleModelError, match="modified after generation"):
        RobotKernels(out)


def test_generate_is_a_no_op_when_current(private_model):
    robot_file, out = private_model
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    result = generate(robot_file, out)
    assert result.returncode == 0 and "up to date" in result.stdout
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_missing_library_is_rebuilt(private_model):
    _, out = private_model
    for so in out.glob("*.so"):
        so.unlink()
    rob = RobotKernels(out)
    assert rob.library.exists()
    assert rob.M1(np.zeros(5), rob.physical_defaults()).shape == (4, 4)


def test_different_geometry_gives_a_different_model(generated_long_arm):
    manifest = json.loads((generated_long_arm / "manifest.json").read_text())
    paper = json.loads((COMMITTED / "manifest.json").read_text())
    assert manifest["geometry"] != paper["geometry"]
    assert manifest["quasi_velocities"]["choice"] == "paper"
    assert manifest["sources"] != paper["sources"]


def test_generate_prints_stages_and_sizes(tmp_path):
    result = generate(ROBOTS / "paper.toml", tmp_path)
    for word in ("derivation", "base parameters", "C generation", "compilation",
                 "n_instructions", "lines of C"):
        assert word in result.stdout
