"""``coopctl check ROBOT_FILE`` validates a robot file as generation reads it, without
generating: exit 0 for every shipped robot file, exit 2 with every error of a two-link file
named (file, key, reason; one line each), the URDF form's refusals too — and the runtime
imports neither the generator nor sympy to do it."""
from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import ROBOTS, run_module
from coopctl.model_format.robot_file import ROBOT_FILE_KEYS
from modelgen import two_link_file, urdf_robot_file

PAPER = (ROBOTS / "paper.toml").read_text()


def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


@pytest.mark.parametrize("name", sorted(path.stem for path in ROBOTS.glob("*.toml")))
def test_every_shipped_robot_file_is_valid_and_nothing_is_generated(name, tmp_path):
    checked = run_module("coopctl", "check", str(ROBOTS / f"{name}.toml"), cwd=tmp_path)
    assert checked.returncode == 0 and checked.stderr == "", checked.stderr
    assert checked.stdout.startswith(f"ok: robot file {name} (") and checked.stdout.count("\n") == 1
    assert list(tmp_path.iterdir()) == []                   # no generated/ folder, nothing written


def test_every_error_of_a_two_link_file_is_named_at_once(tmp_path):
    """Four independent mistakes, four lines, each naming the file and its key."""
    text = "colour = 'red'\n" + PAPER
    text = _edit(text, "r = 0.5 ", "r = -0.5 ")
    text = _edit(text, "mass = 6.0", "mass = -6.0")
    text = text[:text.index("[link2]")]
    path = tmp_path / "broken.toml"
    path.write_text(text)
    checked = run_module("coopctl", "check", str(path), cwd=tmp_path)
    assert checked.returncode == 2 and checked.stdout == ""
    lines = checked.stderr.splitlines()
    keys = ["[colour]", "[geometry.r]", "[platform.mass]", "[link2]"]
    assert len(lines) == len(keys), checked.stderr
    for key in keys:
        assert sum(line.startswith(f"error: {path}: {key}: ") for line in lines) == 1, (key, checked.stderr)
    assert not (tmp_path / "generated").exists()


def test_a_urdf_robot_files_refusal_names_its_key(tmp_path):
    text = _edit((ROBOTS / "tiago.toml").read_text(), 'left_wheel = "wheel_left_joint"', 'left_wheel = "wheel_left"')
    path = tmp_path / "tiago.toml"
    path.write_text(text)
    checked = run_module("coopctl", "check", str(path), cwd=tmp_path)
    assert checked.returncode == 2 and checked.stdout == "" and checked.stderr.count("\n") == 1
    assert "wheel_left" in checked.stderr and checked.stderr.startswith("error: ")


def test_the_runtime_checks_a_robot_file_without_importing_the_generator():
    probe = ("import sys\nfrom coopctl.cli import main\n"
             f"status = main(['check', {str(ROBOTS / 'paper.toml')!r}])\n"
             "print(status, 'modelgen' in sys.modules, 'sympy' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert done.stdout.splitlines()[-1] == "0 False False", done.stderr


def test_the_runtime_knows_a_robot_files_own_keys():
    shared = {"name", "description"}
    assert ROBOT_FILE_KEYS == (set(two_link_file._TOP_KEYS) | set(urdf_robot_file.TOP_KEYS)) - shared
