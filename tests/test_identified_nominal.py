"""A scenario's controller on the nominal parameters of another robot file of the same robot
(``nominal_robot_file``: the identified robot file ``coopctl identify`` writes), the plant on
its own robot file's; a robot file of another robot is refused naming the key. And the study
of issue 20 (tests/study_identified_nominal.py) on a short run: TIAGo identified from
noise-free model-plant logs, as ``tiago_pair``'s nominal model, tracks as the truth does."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import ROBOTS, generate, scenario_text, write_scenario
from coopctl.model.robot import load_robot
from coopctl.model_format.errors import InputError
from coopctl.scenario.scenario_file import load_scenario

LINK1, HEAVIER_LINK1 = "mass = 1.0\ncom = [0.0, 0.0, 0.5]\n", "mass = 1.7\ncom = [0.02, 0.0, 0.55]\n"
"""The paper robot's link 1, and the same robot's with other parameters."""
PAPER_NOMINAL = "[nominal_inertials]\n"
"""The paper scenario's table of nominal inertials (platform, wheel, link 2)."""


@pytest.fixture(scope="module")
def heavier_paper(tmp_path_factory):
    """The paper robot named paper_heavier, its link 1 heavier and offset, generated."""
    folder = tmp_path_factory.mktemp("heavier")
    text = (ROBOTS / "paper.toml").read_text().replace('name = "paper"\n', 'name = "paper_heavier"\n')
    assert text.count(LINK1) == 1
    robot_file = folder / "paper_heavier.toml"
    robot_file.write_text(text.replace(LINK1, HEAVIER_LINK1))
    result = generate(robot_file, folder / "models" / "paper_heavier")
    assert result.returncode == 0, result.stderr
    return robot_file


def test_the_controller_takes_the_nominal_robot_files_parameters_and_the_plant_keeps_its_own(tmp_path,
                                                                                            heavier_paper):
    """Scenario-wide (the paper scenario's nominal inertials taken out): the nominal parameters
    are the other file's model's, the plant's truth stays the robot file's, the controller's
    model is the robot file's. Given on each [[robot]], with the scenario's nominal inertials
    of the platform, the wheels and link 2: those apply over it, link 1 is the other file's."""
    paper, heavier = load_robot("paper"), load_robot(heavier_paper.parent / "models" / "paper_heavier")
    assert heavier.standard_names == paper.standard_names
    link1 = [k for k, name in enumerate(paper.standard_names) if name.startswith("link1.")]
    assert not np.allclose(heavier.standard_defaults()[link1], paper.standard_defaults()[link1])
    models = f'models = ["{heavier_paper.parent / "models"}"]\n'
    shipped_text = scenario_text()
    table = shipped_text[shipped_text.index(PAPER_NOMINAL):shipped_text.index("\n\n", shipped_text.index(PAPER_NOMINAL))]
    text = scenario_text(("duration = 10.0\n", f'duration = 10.0\n{models}nominal_robot_file = "{heavier_paper}"\n'),
                         (table, ""))
    scenario = load_scenario(write_scenario(tmp_path, text))
    shipped = load_scenario("paper")
    for controlled, plant in zip(scenario.controller.robots, scenario.plant.robots):
        assert np.array_equal(controlled.nominal_parameters, heavier.standard_defaults())
        assert np.array_equal(plant.true_parameters, paper.standard_defaults())
        assert controlled.model == shipped.controller.robots[0].model
    text = scenario_text(("duration = 10.0\n", f"duration = 10.0\n{models}"),
                         *((grasp, f'nominal_robot_file = "{heavier_paper}"\n{grasp}')
                           for grasp in ("grasp = [-0.5, 0.0", "grasp = [0.5, 0.0")))
    mass = paper.standard_names.index("link2.m")
    for controlled, nominal in zip(load_scenario(write_scenario(tmp_path, text, "per_robot")).controller.robots,
                                   shipped.controller.robots):
        assert np.array_equal(controlled.nominal_parameters[link1], heavier.standard_defaults()[link1])
        assert controlled.nominal_parameters[mass] == nominal.nominal_parameters[mass] == 2.0


def test_a_nominal_robot_file_of_another_robot_is_refused_naming_the_key(tmp_path):
    """``tall`` has other lengths (its generated code another geometry): not the paper robot
    with other parameters."""
    text = scenario_text(("duration = 10.0\n", f'duration = 10.0\nnominal_robot_file = "{ROBOTS / "tall.toml"}"\n'))
    path = write_scenario(tmp_path, text)
    with pytest.raises(InputError) as refused:
        load_scenario(path)
    message = str(refused.value)
    assert str(path) in message and "[nominal_robot_file]" in message and "with other parameters" in message


def test_a_nominal_robot_file_without_a_generated_model_is_refused_saying_how_to_generate_it(tmp_path):
    robot_file = tmp_path / "paper_nowhere.toml"
    robot_file.write_text((ROBOTS / "paper.toml").read_text().replace('name = "paper"\n', 'name = "paper_nowhere"\n'))
    text = scenario_text(("duration = 10.0\n", f'duration = 10.0\nnominal_robot_file = "{robot_file}"\n'))
    with pytest.raises(InputError) as refused:
        load_scenario(write_scenario(tmp_path, text))
    assert "[nominal_robot_file]" in str(refused.value) and "modelgen generate" in str(refused.value)


@pytest.mark.slow
def test_tiago_identified_from_noise_free_logs_as_tiago_pairs_nominal_tracks_as_the_truth(tmp_path):
    """The study's command sequence (excitation 20 s, the model plant, the truth TIAGo ±30 %
    seed 1), tiago_pair 2 s: with the identified robot file as the nominal one (loaded through
    ``nominal_robot_file``), every tracking metric is the one the truth as the nominal model
    gives, to 1e-4 of its value (noise-free logs identify the truth's base parameters to 1e-6,
    test_identify.py), and differs from the URDF nominal's."""
    import study_identified_nominal as study

    result = study.study("model", 20.0, tmp_path, pair_duration=2.0)
    runs = result["tiago_pair"]
    assert all(run["completed"] for run in runs.values())
    for key in study.METRICS[:-1]:
        assert runs["identified"][key] == pytest.approx(runs["truth"][key], rel=1e-4), key
    assert runs["urdf"]["max_position_error_window"] != pytest.approx(runs["truth"]["max_position_error_window"],
                                                                      rel=1e-2)
