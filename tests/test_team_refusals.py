"""Teams of redundant robots refused before the run (issue 17, item 6): a posture of the wrong
length, a grasp the arm cannot reach (with the reach it has), an object task the arms cannot
realise (spatial6 with the paper's 2-DOF arms: the robot and the directions it misses) and a
start on a joint limit — each an ``InputError`` naming the file and the key from the Python
API, and exit 2 with that one line from ``coopctl check`` and ``coopctl run`` (nothing run,
nothing written)."""
from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import SCENARIOS, run_module, scenario_text, write_scenario
from coopctl.control.controller import Controller
from coopctl.control.structure import load_team
from coopctl.model_format.errors import InputError
from coopctl.scenario.scenario_file import load_scenario
from coopctl.dynamics.closure import JOINT_MARGIN
from coopctl.sim.setup import TASK_DIRECTIONS, _refuse_joints_at_limits, initial_configurations, setup

TIAGO_PAIR = (SCENARIOS / "tiago_pair.toml").read_text()
POSTURE = "posture = [0.152, 0.628, 0.633, -0.986, 2.029, 1.108, 1.102, -1.685]"
HEIGHT = "x0 = [0.0, 0.0, 0.85, 0.0]"

PAPER_SPATIAL6 = (('[object]', '[object]\ntask = "spatial6"'),
                  ("inertia = 1.0 ", "inertia = [1.0, 1.0, 1.0] "),
                  ("nominal_inertia = 0.5", "nominal_inertia = [0.5, 0.5, 0.5]"),
                  ("grasp = [-0.5, 0.0, 0.0, 0.0]", "grasp = [-0.5, 0.0, 0.0, 0.0, 0.0, 0.0]"),
                  ("grasp = [0.5, 0.0, 0.0, 3.141592653589793]", "grasp = [0.5, 0.0, 0.0, 0.0, 0.0, 3.141592653589793]"),
                  ("lambda_Id = [5.0, 0.0, 0.0, 0.0]", "lambda_Id = [5.0, 0.0, 0.0, 0.0, 0.0, 0.0]"),
                  ('kappa = "paper"', 'kappa = "off"'))
"""The paper scenario with a spatial6 object (grasps, inertia and λ_Id of its sizes)."""


def tiago_with_a_paper_robot() -> str:
    """``tiago_pair`` with its second robot the paper's (no posture or disturbance of
    TIAGo's size, the nominal inertials the models' own)."""
    head, _, rest = TIAGO_PAIR.partition("[nominal_inertials]")
    first, _, second = rest.partition("[[robot]]")[2].partition("[[robot]]")
    second = re.sub(r"(?m)^(posture|disturbance) = .*$", "", second)
    return scenario_text(base=head + "[[robot]]" + first + "[[robot]]\nrobot_file = \"../../../modelgen/robots/paper.toml\""
                         + second)


def refused_by_the_command_line(path, key: str, reason: str, tmp_path) -> str:
    """The one line ``coopctl check`` and ``coopctl run`` print, exit 2, nothing written."""
    lines = []
    for command in (["check", str(path)], ["run", str(path), "--out", str(tmp_path / "out")]):
        result = run_module("coopctl", *command)
        assert result.returncode == 2 and result.stdout == "", (command, result.stdout, result.stderr)
        assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr, result.stderr
        assert str(path) in result.stderr and f"[{key}]" in result.stderr and reason in result.stderr, result.stderr
        lines.append(result.stderr)
    assert not (tmp_path / "out").exists()
    return lines[0]


def test_a_posture_of_the_wrong_length_is_refused_on_load(tmp_path):
    """A redundant robot's posture has one entry per joint (n − 3 = 8 for TIAGo): refused
    when the file is read, before any model is built (the validator's check, which was there)."""
    path = write_scenario(tmp_path, scenario_text((POSTURE, POSTURE.replace(", -1.685]", "]")), base=TIAGO_PAIR))
    with pytest.raises(InputError) as error:
        load_scenario(path)
    assert str(path) in str(error.value) and "[robot[0].posture]" in str(error.value)
    assert "expected 8 numbers, got 7" in str(error.value)
    refused_by_the_command_line(path, "robot[0].posture", "expected 8 numbers, got 7", tmp_path)


def test_a_grasp_out_of_reach_is_refused_with_the_reach_the_arm_has(tmp_path):
    """The box at 2.5 m, above any TIAGo's reach (its torso lifts the arm's first joint to
    about 1.2 m; PAL gives the arm an 87 cm reach): refused by the closure's inverse kinematics
    with how near the gripper gets and the arm's reach (the set-up's check, which was there)."""
    path = write_scenario(tmp_path, scenario_text((HEIGHT, "x0 = [0.0, 0.0, 2.5, 0.0]"), base=TIAGO_PAIR))
    with pytest.raises(InputError) as error:
        setup(load_scenario(path), compile=False)
    message = str(error.value)
    assert str(path) in message and "[robot[0].heading]" in message and "does not close the chain" in message
    assert "[-0.6, 0.0, 2.5]" in message                               # the grasp point, on the box's end
    nearest = float(re.search(r"no nearer than ([0-9.e+-]+)", message).group(1))
    reach = float(re.search(r"the arm reaches about ([0-9.e+-]+) m", message).group(1))
    assert 0.5 < nearest < 2.5 and 0.8 < reach < 1.5
    refused_by_the_command_line(path, "robot[0].heading", "the arm reaches about", tmp_path)


def _missing(message: str) -> list[str]:
    return message.split("has no motion in ")[1].strip().split(", ")


def test_spatial6_with_the_papers_arms_is_refused_naming_the_robot_and_the_directions(tmp_path):
    """The paper's arm (platform, yaw and pitch: 4 quasi-velocities) moves its gripper along x, y
    and z and turns it about the vertical; it cannot realise a six-direction grasp. Refused
    naming the robot and two missing directions, by the set-up step before the controller's
    structure (whose coupled base set needs arms that realise the task: before the fix this
    was CasADi's "solve: A not square" traceback) — and by the step API's Controller."""
    path = write_scenario(tmp_path, scenario_text(*PAPER_SPATIAL6), "paper_spatial6")
    scenario = load_scenario(path)
    with pytest.raises(InputError) as error:
        setup(scenario, compile=False)
    message = str(error.value)
    assert "[robot[0].robot_file]" in message and "paper cannot realise the object's spatial6 task" in message
    missing = _missing(message)
    assert len(missing) == 2 and set(missing) <= set(TASK_DIRECTIONS) - {"x", "y", "yaw (about z)"}
    line = refused_by_the_command_line(path, "robot[0].robot_file", "cannot realise the object's spatial6 task",
                                       tmp_path)
    assert _missing(line) == missing                                    # no warning on the way either
    with pytest.raises(InputError, match=r"\[robot\[0\]\.robot_file\]: paper cannot realise .* 4 quasi-velocities "
                                         r"for the task's 6 directions"):
        Controller(scenario)


def test_a_mixed_team_names_the_robot_that_cannot_realise_the_task(tmp_path):
    """TIAGo (10 quasi-velocities) with a paper robot on a spatial6 box: the paper robot,
    robot[1], is the one refused."""
    path = write_scenario(tmp_path, tiago_with_a_paper_robot(), "mixed_spatial6")
    scenario = load_scenario(path)
    assert [r.model.name for r in scenario.controller.robots] == ["tiago", "paper"]
    with pytest.raises(InputError) as error:
        setup(scenario, compile=False)
    assert "[robot[1].robot_file]" in str(error.value) and "paper cannot realise" in str(error.value)
    assert len(_missing(str(error.value))) == 2


@pytest.mark.parametrize("height", [0.6, 1.5])
def test_the_closure_keeps_the_joints_off_their_limits(height, tmp_path):
    """The box low (0.6 m) or high (1.5 m), where TIAGo's torso would end its 0–0.35 m travel: the
    closure's inverse kinematics keeps every joint JOINT_MARGIN of its range inside its limits
    (it once left the torso on a limit, where the null space's barrier is infinite: the state
    derivative was NaN at t = 0)."""
    path = write_scenario(tmp_path, scenario_text((HEIGHT, f"x0 = [0.0, 0.0, {height}, 0.0]"), base=TIAGO_PAIR))
    prepared = setup(load_scenario(path), compile=False)
    for rob, q in zip(prepared.team.robots, prepared.q0):
        lower, upper = rob.joint_limits()
        margin = JOINT_MARGIN * (upper - lower) * (1 - 1e-9)
        assert np.all(q[3:] >= lower + margin) and np.all(q[3:] <= upper - margin)


def test_a_start_on_a_joint_limit_is_refused():
    """A redundant robot whose initial pose puts a joint on its limit is refused, naming the
    robot, the joint and its range (the barrier is infinite there)."""
    scenario = load_scenario("tiago_pair")
    prepared = setup(scenario, compile=False)
    rob, q = prepared.team.robots[0], prepared.q0[0].copy()
    q[3] = 0.0                                      # the torso at the bottom of its travel
    with pytest.raises(InputError) as error:
        _refuse_joints_at_limits(scenario, scenario.plant.robots[0], rob, q)
    assert "tiago's joint torso_lift_joint at 0, on its limit [0, 0.35]" in str(error.value)


def test_the_shipped_team_starts_inside_its_joint_limits():
    """``tiago_pair`` itself starts with every joint strictly inside its limits."""
    scenario = load_scenario("tiago_pair")
    team = load_team(scenario.controller)
    for rob, q in zip(team.robots, initial_configurations(scenario, team)):
        lower, upper = rob.joint_limits()
        assert np.all(lower < q[3:]) and np.all(q[3:] < upper)
