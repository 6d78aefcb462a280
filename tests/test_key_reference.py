"""The docs' key reference is rendered from the declarations the validators use, and the
validators take their defaults and ranges from them; the robot-file reference from the keys the
robot-file readers accept, its defaults and ranges checked against what the readers do."""
import numpy as np
import pytest

from conftest import PROJECT, ROBOTS, run_module, scenario_text, write_scenario
from coopctl.model_format.errors import InputError
from coopctl.scenario import schema
from coopctl.scenario.keys import REQUIRED, TABLE, TABLES, Derived
from coopctl.scenario.scenario_file import load_scenario
from coopctl.studies import sweep_schema
from coopctl.studies.sweep import AXES
from modelgen import robot_file_keys
from modelgen.robot_file import load_robot_file
from modelgen.toml_file import LENGTH_RANGE

REFERENCES = {"scenario-keys.md": ("coopctl.scenario.schema", schema.reference),
              "sweep-keys.md": ("coopctl.studies.sweep_schema", sweep_schema.reference),
              "robot-keys.md": ("modelgen.robot_file_keys", robot_file_keys.reference)}


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_the_committed_reference_is_a_fresh_rendering(name):
    module, reference = REFERENCES[name]
    committed = (PROJECT / "docs" / "reference" / name).read_text()
    assert committed == reference(), f"regenerate it: python -m {module} > docs/reference/{name}"
    printed = run_module(module)
    assert printed.returncode == 0 and printed.stdout == committed


def _keys(table, path=""):
    for key in table.keys + tuple(k for keys in (table.variants.keys.values() if table.variants else ()) for k in keys):
        yield f"{path}{key.name}", key
        if key.table is not None:
            yield from _keys(key.table, f"{path}{key.name}.")


def test_the_reference_lists_every_key_with_its_kind_default_and_meaning():
    for table, reference in ((schema.SCENARIO, schema.reference()), (sweep_schema.SWEEP, sweep_schema.reference())):
        for dotted, key in _keys(table):
            assert key.meaning and f"| `{key.name}` |" in reference, dotted
            if key.kind in (TABLE, TABLES):
                brackets = f"[[{dotted}]]" if key.kind == TABLES else f"[{dotted}]"
                assert f"## `{brackets}`" in reference, dotted


def test_the_sweep_axes_are_declared():
    assert tuple(key.name for key in sweep_schema.AXIS_KEYS.keys) == AXES


def test_the_loader_takes_its_defaults_from_the_declarations(tmp_path):
    """A scenario that leaves out [monitor], dt, Gamma and the integral law's settings gets
    the declared defaults."""
    text = scenario_text(("dt = 0.001\n", ""), ("Gamma = 0.5", "force_law = 'integral'"), ('kappa = "paper"', ""))
    assert "dt =" not in text and "Gamma" not in text and "[monitor]" not in text
    scenario = load_scenario(write_scenario(tmp_path, text))
    monitor = {key.name: key.default for key in schema.MONITOR.keys}
    assert {k: getattr(scenario.monitor, k) for k in monitor} == monitor
    law = scenario.controller.force_law
    integral = {key.name: key.default for key in schema.CONTROLLER.variants.keys["integral"]}
    assert np.array_equal(law.K_fi, integral["K_fi"] * np.eye(4)) and np.array_equal(law.K_fp, integral["K_fp"] * np.eye(4))
    assert (law.estimator, law.estimator_weight, law.estimator_prior, law.estimator_filter, law.estimator_time) == \
        tuple(integral[k] for k in ("force_estimator", "estimator_weight", "estimator_prior", "estimator_filter",
                                    "estimator_time"))
    assert scenario.controller.gains.Gamma == schema.CONTROLLER.key("Gamma").default
    assert scenario.dt == schema.SCENARIO.key("dt").default


def test_required_keys_have_no_default_and_computed_ones_say_how():
    for table in (schema.SCENARIO, sweep_schema.SWEEP):
        for dotted, key in _keys(table):
            assert key.default is REQUIRED or not key.required, dotted
            if isinstance(key.default, Derived):
                assert key.default.text, dotted


def test_the_robot_file_reference_says_what_the_readers_do(tmp_path):
    """Left out, name, description and quasi_velocities are the file's name, "" and unicycle;
    a length at the range's bounds is read, one beyond them refused naming its key."""
    text = (ROBOTS / "paper.toml").read_text()
    for line in ('name = "paper"\n', 'quasi_velocities = "unicycle"\n'):
        assert line in text
        text = text.replace(line, "")
    text = "\n".join(line for line in text.splitlines() if not line.startswith("description")) + "\n"
    path = tmp_path / "my_robot.toml"
    path.write_text(text)
    read = load_robot_file(path)
    assert (read.name, read.description, read.quasi_velocities) == ("my_robot", "", "unicycle")
    reference = robot_file_keys.reference()
    assert '| `name` | string |  | the file\'s name |' in reference and '| `quasi_velocities` |' in reference
    low, high = LENGTH_RANGE
    assert f"| {robot_file_keys._number(low)} to {robot_file_keys._number(high)} m |" in reference
    for value, accepted in ((low, True), (high, True), (low * 0.99, False), (high * 1.01, False)):
        path.write_text(text.replace("l_1 = ", f"l_1 = {value!r}  # ", 1))
        if accepted:
            assert load_robot_file(path).geometry["l_1"] == value
        else:
            with pytest.raises(InputError) as refused:
                load_robot_file(path)
            assert refused.value.key == "geometry.l_1"
