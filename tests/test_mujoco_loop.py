"""The MuJoCo plant through the one rollout driver: the controller's step API on MuJoCo with
the model's λ_I tracks as on the model plant, the records are the model plant's layouts
(the state's x_od exactly the model plant's), and the driver's record keeping holds."""
import json

import numpy as np
import pytest

from coopctl.sim.mujoco.chunk_source import MUJOCO_RECORDS
from coopctl.sim.mujoco.simulate import simulate_mujoco
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate


@pytest.fixture(scope="module")
def one_second():
    prepared = setup(load_scenario("paper", {"duration": 1.0, "metrics": {"window": [0.5, 1.0]}}))
    return prepared, simulate_mujoco(prepared, force="model"), simulate(prepared)


def test_model_force_feed_reproduces_the_model_plant(one_second):
    """λ_I fed from the model (the model plant's exact force loop) at MuJoCo's state: the
    object tracks as on the model plant, to the compliance of contacts and grasps; the
    platforms roll without slipping to the soft contacts' mm/s; what MuJoCo measures (ζ̇,
    ẍ_o, the wrist sensors' λ_I) is near the model's."""
    prepared, mj, model = one_second
    assert mj.completed, mj.message
    assert np.array_equal(mj.t, model.t)
    scale = np.linalg.norm(model.outputs["e_o"], axis=1).max()
    assert np.abs(mj.outputs["e_o"] - model.outputs["e_o"]).max() < 0.02 * scale
    assert mj.metrics["max_lateral_slip"] < 5e-3 and mj.metrics["max_tilt"] < 1e-3
    assert np.abs(mj.outputs["lateral_slip"]).max() == pytest.approx(mj.metrics["max_lateral_slip"])
    assert mj.outputs["wheel_friction"].max() == pytest.approx(mj.metrics["max_wheel_friction"])
    assert mj.metrics["max_wheel_slip"] < 5e-3 and mj.metrics["min_wheel_load"] > 0
    assert np.abs(mj.outputs["zeta_dot"] - model.outputs["zeta_dot"]).max() < 0.02 * np.abs(model.outputs["zeta_dot"]).max()
    late = mj.t >= 0.2                          # past the start's contact transients
    assert (np.abs(mj.outputs["xddot_o"] - model.outputs["xddot_o"])[late].max()
            < 0.05 * np.abs(model.outputs["xddot_o"]).max())
    # the sensors' internal force follows the model's to a few newtons (the compliant chain)
    assert np.abs(mj.outputs["lambda_I_measured"] - model.outputs["lambda_I"])[late].max() < 2.0
    assert mj.metrics["max_closure_residual"] < 1e-4


def test_records_are_the_model_plants_layouts(one_second):
    """The state record's x_od is the model plant's (Simpson's rule is its RK4 on ẋ_od) to
    round-off; ∫rᵀK_p r, by the trapezoidal rule of the recorded r, is the model's within the
    tracking difference; λ_I is the one the controller was given (the model plant's at the
    measured state, so the internal-force error is the model plant's order); every MuJoCo
    record is there with its shape."""
    prepared, mj, model = one_second
    assert np.abs(mj.states["x_od"] - model.states["x_od"]).max() < 1e-12
    r = mj.outputs["r"]
    power = np.einsum("ki,ij,kj->k", r, prepared.scenario.controller.gains.K_p, r)
    trapezoid = np.concatenate([[0.0], np.cumsum(prepared.scenario.dt / 2 * (power[:-1] + power[1:]))])
    assert np.allclose(mj.states["dissipation"][:, 0], trapezoid, rtol=1e-12, atol=1e-14)
    assert mj.states["dissipation"][-1, 0] == pytest.approx(model.states["dissipation"][-1, 0], rel=0.05)
    assert mj.metrics["max_e_I_after_1s"] < 3 * model.metrics["max_e_I_after_1s"]
    m, records = prepared.scenario.m, len(mj.t)
    shapes = {"lambda_I_measured": (records, 4), "F_e": (records, m, 4), "lateral_slip": (records, m),
              "tilt": (records, m), "wheel_friction": (records, m),
              "wheel_load": (records, m), "wheel_slip": (records, m), "U_b": (records, 4)}
    assert set(mj.outputs) - set(model.outputs) == set(shapes) == set(MUJOCO_RECORDS) - {"robot_base_estimate"}
    for name, shape in shapes.items():
        assert mj.outputs[name].shape == shape, name
    assert mj.plant["plant"] == "mujoco" and mj.plant["force"] == "model"


def test_kept_records_and_metrics_do_not_depend_on_record_every():
    """MuJoCo and the controller are deterministic: a run keeping every 7th record keeps
    exactly those rows of the full run (and its last), with the metrics of every step."""
    prepared = setup(load_scenario("paper", {"duration": 0.6, "metrics": {"window": [0.0, 0.6]}}))
    full = simulate_mujoco(prepared, force="model")
    sparse = simulate_mujoco(prepared, force="model", record_every=7)
    kept = np.r_[np.arange(0, 601, 7), 600]
    assert np.array_equal(np.round(sparse.t / 1e-3).astype(int), kept)
    for name in ("q", "x_od", "theta_hat"):
        assert np.array_equal(sparse.states[name], full.states[name][kept]), name
    for name in ("tau", "lambda_I", "F_e", "lateral_slip"):
        assert np.array_equal(sparse.outputs[name], full.outputs[name][kept]), name
    assert sparse.metrics == full.metrics


@pytest.mark.parametrize("broken_at", [None, 700], ids=["whole run", "MuJoCo breaks in the chunk ahead"])
def test_two_threads_give_the_records_of_one(monkeypatch, broken_at):
    """With two threads a chunk's records are assembled while the next chunk is stepped: the
    same records, metrics and end as on one thread, bit for bit — also when MuJoCo resets in
    the chunk stepped ahead (here at step 700, in the second chunk)."""
    from coopctl.sim.mujoco.plant import MujocoPlant
    if broken_at is not None:
        step = MujocoPlant.step

        def resets_at(self, tau):
            return step(self, tau) and round(self.t / self.control_period) < broken_at
        monkeypatch.setattr(MujocoPlant, "step", resets_at)
    prepared = setup(load_scenario("paper_measured_forces", {"duration": 1.6, "metrics": {"window": [0.0, 1.6]}}))
    one, two = (simulate_mujoco(prepared, force="measured", threads=n) for n in (1, 2))
    assert one.completed == (broken_at is None) and one.message == two.message
    if broken_at is not None:
        assert len(one.t) == broken_at and "unstable" in one.message
    assert np.array_equal(one.t, two.t)
    for kind in ("states", "outputs"):
        a, b = getattr(one, kind), getattr(two, kind)
        assert set(a) == set(b) and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a), kind
    assert json.dumps(one.metrics, sort_keys=True) == json.dumps(two.metrics, sort_keys=True)


def test_mujocos_instability_stops_the_run_with_its_diagnosis(tmp_path, monkeypatch):
    """With the model plant's bounds and the wheels' ground check lifted, the paper's law on
    measured forces drives MuJoCo to a non-finite acceleration within milliseconds: the run
    stops at the record MuJoCo spoiled, with MuJoCo's own message and why the law fails,
    keeps the good records before it, and MuJoCo's warning is kept in memory, never logged
    into the working folder."""
    from coopctl.sim.mujoco import plant
    from coopctl.sim.mujoco import simulate as mujoco_simulate
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(mujoco_simulate, "wheels_off_the_ground", lambda load: np.zeros(load.shape, bool))
    prepared = setup(load_scenario("paper", {
        "duration": 0.5, "metrics": {"window": [0.0, 0.5]},
        "monitor": {"max_closure_residual": 1e3, "max_state": 1e12, "max_cond_J_e": 1e12}}))
    run = simulate_mujoco(prepared, force="measured")
    assert not run.completed and run.message.startswith("stopped at t = ")
    assert "MuJoCo found a bad qacc" in run.message and "paper's force law" in run.message
    assert 0 < len(run.t) < 10 and np.isfinite(run.states["q"]).all() and np.isfinite(run.outputs["tau"]).all()
    assert any("unstable" in warning for warning in plant.WARNINGS)
    assert list(tmp_path.iterdir()) == []
