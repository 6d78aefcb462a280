"""The controller step API (MODEL §5, §6): every output of the compiled step against the
model-plant simulation and against the step as it was before it was compiled whole (the
desired motion by Gauss–Legendre quadrature in Python, the law through casadi's call);
every desired-motion family against its own derivatives, its closed form and an independent
quadrature; the compiled x_od at irregular call times; buffers, copies and threads."""
import math
import threading

import numpy as np
import pytest

from conftest import derivative
from coopctl.control.controller import MAX_GAP_PANELS, Controller, controller_function
from coopctl.dynamics.grasps import spec_lever_arms
from coopctl.symbolic.kernel import Kernel
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import initial_configurations, setup
from coopctl.sim.simulate import simulate
from coopctl.control.desired_motion import PANEL

SHORT = {"duration": 1.5, "metrics": {"window": [0.5, 1.5]}}
PLANTS = {"paper": ("paper", {"controller": {"kappa": "paper"}}),
          "kappa off": ("paper", {"controller": {"kappa": "off"}}),
          "kappa model": ("paper", {"controller": {"kappa": "model"}}),
          "mixed team": ("mixed_team", {})}


@pytest.fixture(scope="module", params=list(PLANTS))
def plant_run(request):
    """A 1.5 s model-plant run (every step recorded) and a controller of the same set-up."""
    name, overrides = PLANTS[request.param]
    prepared = setup(load_scenario(name, {**SHORT, **overrides}))
    res = simulate(prepared)
    assert res.completed
    return res, Controller(prepared.scenario)


def recorded(res, k):
    """(t, x_o, ẋ_o, q (m × 5), ϑ̂, λ_I) of record k: what the step API is fed."""
    s = res.states
    return (res.t[k], s["x_o"][k], s["xdot_o"][k], s["q"][k], s["theta_hat"][k],
            res.outputs["lambda_I"][k])


def packed_state(res, k):
    layout = res.structure.state_layout
    return layout.pack({b: res.states[b][k] for b in layout.blocks})


def scale(*arrays) -> float:
    return max(1.0, *(np.abs(a).max() for a in arrays))


def test_every_output_equals_the_simulated_law(plant_run):
    """Fed each recorded state and the recorded λ_I in turn (t advancing a step a call), the
    step returns what the simulation applied: τ, e_o, r, κ as recorded; ϑ̂̇ the theta_hat
    block of the state derivative there; U_a and U_b the split of the recorded generalised
    input U = B¹τ into its motion part and J_eᵀ W U_b (J_e⁻ᵀU = J_o a + W U_b, J_oᵀW = 0,
    so U_b = (WᵀW)⁻¹Wᵀ J_e⁻ᵀ U); and for κ ``paper`` and ``off`` U_b = λ_Id − K_f e_I − κ ẍ_od
    from the recorded λ_I, κ and ẍ_od."""
    res, controller = plant_run
    sc, structure = res.scenario, res.structure
    robots = res.setup.team.robots
    grasps = [r.grasp for r in sc.controller.robots]
    lever = spec_lever_arms(grasps)
    assert lever is not None                 # the grasps of MODEL §2: W is the object's table
    rhs = Kernel(structure.compiled["rhs_state"])
    theta_block = structure.state_layout.slice("theta_hat")
    K_f, lambda_Id = np.asarray(sc.controller.gains.K_f), np.asarray(sc.controller.gains.lambda_Id)
    errors = dict.fromkeys(["tau", "e_o", "r", "kappa", "theta_hat_dot", "U_a", "U_b", "U_b formula"], 0.0)
    for k in range(len(res.t)):
        t, x_o, xdot_o, q, theta_hat, lambda_I = recorded(res, k)
        out = controller.step(t, x_o, xdot_o, q, theta_hat, lambda_I)
        tau = res.outputs["tau"][k]
        errors["tau"] = max(errors["tau"], np.abs(out.tau - tau).max() / scale(tau))
        errors["e_o"] = max(errors["e_o"], np.abs(out.e_o - res.outputs["e_o"][k]).max())
        errors["r"] = max(errors["r"], np.abs(out.r - res.outputs["r"][k]).max())
        kappa = res.outputs["kappa"][k, 0]
        errors["kappa"] = max(errors["kappa"], abs(out.kappa - kappa) / max(1.0, abs(kappa)))
        rate = rhs(t, packed_state(res, k), res.schedule[k], res.setup.parameters)[theta_block]
        errors["theta_hat_dot"] = max(errors["theta_hat_dot"],
                                      np.abs(out.theta_hat_dot - rate).max() / scale(rate))
        U = np.concatenate([rob.B1(qi) @ ti for rob, qi, ti in zip(robots, q, tau)])
        J_e = [rob.J_e(qi) for rob, qi in zip(robots, q)]
        W = robots[0].object.W(x_o, lever)
        wrench = np.concatenate([np.linalg.solve(J.T, U[4 * i:4 * i + 4]) for i, J in enumerate(J_e)])
        U_b = np.linalg.solve(W.T @ W, W.T @ wrench)
        JW = W @ U_b
        U_a = U - np.concatenate([J.T @ JW[4 * i:4 * i + 4] for i, J in enumerate(J_e)])
        errors["U_b"] = max(errors["U_b"], np.abs(out.U_b - U_b).max() / scale(U_b))
        errors["U_a"] = max(errors["U_a"], np.abs(out.U_a - U_a).max() / scale(U_a))
        if sc.controller.kappa in ("paper", "off"):
            formula = lambda_Id - K_f @ (lambda_I - lambda_Id) - kappa * res.outputs["xddot_od"][k]
            errors["U_b formula"] = max(errors["U_b formula"],
                                        np.abs(out.U_b - formula).max() / scale(formula))
    if sc.controller.kappa == "paper":
        assert np.abs(res.outputs["kappa"]).min() > 1.0       # κ is there to be compared
    limits = {"tau": 1e-11, "e_o": 1e-12, "r": 1e-12, "kappa": 1e-12, "theta_hat_dot": 1e-10,
              "U_a": 1e-10, "U_b": 1e-10, "U_b formula": 1e-12}
    assert all(errors[key] <= limits[key] for key in errors), errors


class PythonQuadratureStep:
    """The step as it was before the desired motion was compiled in: x_od advanced by
    composite 8-node Gauss–Legendre quadrature in Python (panels of at most 0.25 s), ẋ_od,
    ẍ_od from the family, and the law through casadi's call."""

    def __init__(self, prepared):
        self.desired = prepared.scenario.controller.desired
        structure = prepared.structure.controller
        self.law = controller_function(structure)
        self.P = structure.parameters(prepared.scenario.controller)
        self.t, self.x = 0.0, np.array(self.desired.x0, dtype=float)

    def advance(self, t1):
        xg, wg = np.polynomial.legendre.leggauss(8)
        edges = np.linspace(self.t, t1, max(1, int(np.ceil(abs(t1 - self.t) / 0.25))) + 1)
        position = self.x.copy()
        for a, b in zip(edges[:-1], edges[1:]):
            for x, w in zip(xg, wg):
                position = position + (b - a) / 2 * w * self.desired.derivatives((a + b) / 2 + (b - a) / 2 * x)[0]
        self.t, self.x = t1, position
        v, acc, _ = self.desired.derivatives(t1)
        return np.concatenate([position, v, acc])

    def step(self, t, x_o, xdot_o, q, theta_hat, lambda_I):
        out = self.law(x_o, xdot_o, q.ravel(), theta_hat, lambda_I, t, self.advance(t), self.P)
        return [np.array(value).ravel() for value in out]


def irregular_times(rng, calls, panel):
    """Call times with every kind of spacing: short steps, repeats, gaps of several panels,
    steps back in time."""
    t, times = 0.0, []
    for k in range(calls):
        kind = k % 10
        if kind < 5:
            t += rng.uniform(0.0, 0.02)
        elif kind == 5:
            pass
        elif kind in (6, 7):
            t += rng.uniform(1.2, 6.0) * panel
        else:
            t -= rng.uniform(0.0, 2.5) * panel
        times.append(t)
    return np.array(times)


def test_torques_equal_the_python_quadrature_step(plant_run):
    """τ (and every other output) equal the pre-compiled step's to 1e-12, with t advancing a
    step a call through the run's records and at irregular times (gaps of several panels,
    repeats, steps back)."""
    res, _ = plant_run
    controller, reference = Controller(res.setup.scenario), PythonQuadratureStep(res.setup)
    rng = np.random.default_rng(7)
    times = np.concatenate([res.t, res.t[-1] + irregular_times(rng, 120, PANEL)])
    assert np.sum(np.diff(times) > PANEL) >= 20 and np.sum(np.diff(times) < 0) >= 20
    worst_tau, worst_other = 0.0, 0.0
    for k, t in enumerate(times):
        _, x_o, xdot_o, q, theta_hat, lambda_I = recorded(res, k % len(res.t))
        out = controller.step(t, x_o, xdot_o, q, theta_hat, lambda_I)
        tau, theta_hat_dot, U_a, U_b, e_o, r, kappa = reference.step(t, x_o, xdot_o, q, theta_hat, lambda_I)
        worst_tau = max(worst_tau, np.abs(out.tau.ravel() - tau).max())
        for mine, theirs in ((out.theta_hat_dot, theta_hat_dot), (out.U_a, U_a), (out.U_b, U_b),
                             (out.e_o, e_o), (out.r, r), (out.kappa, kappa)):
            worst_other = max(worst_other, np.abs(mine - theirs).max() / scale(theirs))
    assert worst_tau <= 1e-12 and worst_other <= 1e-12, (worst_tau, worst_other)


# ---- the desired motion ------------------------------------------------------------------
MOTIONS = {
    "paper": {"type": "paper"},
    "paper varied": {"type": "paper", "speed": 0.7, "heading_amplitude": 1.6, "heading_offset": 0.4,
                     "yaw_amplitude": -0.8, "frequency": 1.9},
    "paper fast": {"type": "paper", "heading_amplitude": 2.0, "frequency": 9.0},
    "hold": {"type": "hold"},
    "line": {"type": "line", "velocity": [0.12, -0.05, 0.01, 0.3]},
    "sinusoid": {"type": "sinusoid", "amplitude": [0.3, 0.2, 0.05, 0.5], "frequency": 1.3,
                 "phase": [0.2, -0.4, 1.1, 1.0]},
    "sinusoid fast": {"type": "sinusoid", "amplitude": [0.3, 0.2, 0.05, 0.5], "frequency": 40.0,
                      "phase": [0.2, -0.4, 1.1, 1.0]},
    "paper started": {"type": "paper", "start": 0.8},
    "line started": {"type": "line", "velocity": [0.12, -0.05, 0.01, 0.3], "start": 0.3},
}


def clock(tau, t):
    """σ(t), σ̇, σ̈ of a start from rest (numpy, written out from its definition)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if tau == 0:
        return t, np.ones_like(t), np.zeros_like(t)
    u = t / tau
    erf = np.vectorize(math.erf)(u)
    return t - tau * math.sqrt(math.pi) / 2 * erf, 1 - np.exp(-u * u), 2 * t / tau ** 2 * np.exp(-u * u)


def motion_scenario(name):
    return load_scenario("paper", {**SHORT, "desired": MOTIONS[name]})


def closed_form(motion):
    """(x_od(t) or None, ẋ_od(t), ẍ_od(t)) in numpy, vectorised over t (components × times):
    the family's on the clock σ(t) of its start, x_od(σ), σ̇ ẋ_od(σ), σ̈ ẋ_od(σ) + σ̇² ẍ_od(σ)."""
    position, velocity, acceleration = _family_closed_form(motion)

    def warped(t):
        return clock(motion.start, t)
    return (None if position is None else lambda t: position(warped(t)[0]),
            lambda t: warped(t)[1][None, :] * velocity(warped(t)[0]),
            lambda t: (warped(t)[2][None, :] * velocity(warped(t)[0])
                       + warped(t)[1][None, :] ** 2 * acceleration(warped(t)[0])))


def _family_closed_form(motion):
    p, x0 = motion.parameters, np.array(motion.x0)[:, None]

    def column(value, t):
        return np.asarray(value, dtype=float)[:, None] * np.ones_like(np.atleast_1d(t))[None, :]
    if motion.family == "paper":
        v, a, psi, b, w = (p[k] for k in ("speed", "heading_amplitude", "heading_offset",
                                          "yaw_amplitude", "frequency"))

        def rates(t):
            t = np.atleast_1d(t)
            h, h_dot = a * np.sin(w * t) + psi, a * w * np.cos(w * t)
            zero = np.zeros_like(t)
            return (np.stack([v * np.cos(h), v * np.sin(h), zero, b * np.cos(w * t)]),
                    np.stack([-v * np.sin(h) * h_dot, v * np.cos(h) * h_dot, zero, -b * w * np.sin(w * t)]))
        return None, lambda t: rates(t)[0], lambda t: rates(t)[1]
    if motion.family == "hold":
        return (lambda t: column(motion.x0, t), lambda t: column([0.0] * 4, t),
                lambda t: column([0.0] * 4, t))
    if motion.family == "line":
        velocity = np.asarray(p["velocity"], dtype=float)[:, None]
        return (lambda t: x0 + velocity * np.atleast_1d(t), lambda t: column(p["velocity"], t),
                lambda t: column([0.0] * 4, t))
    A, w, phase = (np.asarray(p[k], dtype=float) for k in ("amplitude", "frequency", "phase"))
    A, phase = A[:, None], phase[:, None]
    return (lambda t: x0 + A * (np.sin(w * np.atleast_1d(t) + phase) - np.sin(phase)),
            lambda t: A * w * np.cos(w * np.atleast_1d(t) + phase),
            lambda t: -A * w * w * np.sin(w * np.atleast_1d(t) + phase))


def romberg(f, t, step):
    """∫₀ᵗ f componentwise: composite Simpson on n and 2n intervals of about ``step``,
    Richardson-extrapolated (error O(step⁶))."""
    n = 2 * max(1, int(np.ceil(abs(t) / (2 * step))))

    def simpson(n):
        y = f(np.linspace(0.0, t, n + 1))
        return t / n / 3 * (y[:, 0] + y[:, -1] + 4 * y[:, 1:-1:2].sum(axis=1) + 2 * y[:, 2:-1:2].sum(axis=1))
    return (16 * simpson(2 * n) - simpson(n)) / 15


def reference_position(motion):
    """x_od(t): the closed form, or (paper) x_od(0) + an independent quadrature of ẋ_od."""
    position, velocity, _ = closed_form(motion)
    if position is not None:
        return lambda t: position(t)[:, 0]
    p = motion.parameters
    step = min(2e-3, 0.02 / (abs(p["frequency"]) * (1 + abs(p["heading_amplitude"]))),
               motion.start / 50 if motion.start else np.inf)
    return lambda t: np.array(motion.x0) + romberg(velocity, t, step)


@pytest.mark.parametrize("name", list(MOTIONS))
def test_desired_motion_against_its_closed_form_and_its_derivatives(name):
    """ẋ_od, ẍ_od equal the family's formulas; ẍ_od is the derivative of ẋ_od and x⃛_od that
    of ẍ_od (central differences, Richardson-extrapolated), at random times; for the paper
    family the independent quadrature reproduces the yaw's closed form φ0 + (b/ω) sin ωt."""
    motion = motion_scenario(name).controller.desired
    _, velocity, acceleration = closed_form(motion)
    rng = np.random.default_rng(3)
    for t in rng.uniform(-5.0, 20.0, 60):
        v, a, j = motion.derivatives(t)
        assert np.allclose(v, velocity(t)[:, 0], rtol=0, atol=1e-13 * scale(v))
        assert np.allclose(a, acceleration(t)[:, 0], rtol=0, atol=1e-13 * scale(a))
        a_fd = derivative(lambda s: motion.derivatives(s[0])[0], np.array([t]), np.array([1.0]))
        j_fd = derivative(lambda s: motion.derivatives(s[0])[1], np.array([t]), np.array([1.0]))
        assert np.allclose(a, a_fd, rtol=0, atol=1e-7 * scale(a, a_fd))
        assert np.allclose(j, j_fd, rtol=0, atol=1e-7 * scale(j, j_fd))
    if motion.family == "paper":
        p, x = motion.parameters, reference_position(motion)
        for t in (0.3, 4.1, 17.0):
            sigma = clock(motion.start, t)[0][0]
            yaw = motion.x0[3] + p["yaw_amplitude"] / p["frequency"] * np.sin(p["frequency"] * sigma)
            assert abs(x(t)[3] - yaw) < 1e-13 and x(t)[2] == motion.x0[2]
    if motion.start:
        v, a, _ = motion.derivatives(0.0)
        assert np.all(v == 0) and np.all(a == 0)          # from rest, with zero acceleration
        late = motion.start * 4
        family = _family_closed_form(motion)[1](late - motion.start * math.sqrt(math.pi) / 2)[:, 0]
        assert np.allclose(motion.derivatives(late)[0], family, rtol=0, atol=1e-6 * scale(family))


@pytest.fixture(scope="module", params=list(MOTIONS))
def motion_controller(request):
    sc = motion_scenario(request.param)
    controller = Controller(sc)
    return request.param, sc, controller, initial_configurations(sc, controller.structure.team)


def test_compiled_desired_motion_at_regular_and_irregular_times(motion_controller):
    """The step's x_od (the controller's state, and x_o − e_o) equals the closed form or the
    independent quadrature, and its ẋ_od (ẋ_o − r + K_o e_o) the closed form, to round-off
    (1e-12, or 8 roundings of x_od per call when more calls have added up): a step a
    millisecond for 2 s, then at irregular times — repeats, gaps of several panels, steps
    back. Non-finite times, jumps of more than MAX_GAP_PANELS panels and non-finite or wrongly
    shaped measurements are refused and leave the state and the desired motion as they were."""
    name, sc, controller, q0 = motion_controller
    motion = sc.controller.desired
    x_ref, (_, v_ref, _) = reference_position(motion), closed_form(motion)
    # fast motions and starts from rest (the panel at most τ/4): shorter panels
    assert (controller.panel_length < PANEL) == ("fast" in name or motion.start > 0)
    K_o = np.asarray(sc.controller.gains.K_o)
    q, theta_hat, lambda_I = np.array(q0), controller.theta_hat0, sc.controller.gains.lambda_Id
    rng = np.random.default_rng(11)
    regular = np.arange(1, 2001) * 1e-3
    times = np.concatenate([regular, regular[-1] + irregular_times(rng, 200, controller.panel_length)])
    assert np.sum(np.diff(times) > controller.panel_length) >= 30 and np.sum(np.diff(times) < 0) >= 30
    worst_x, worst_v = 0.0, 0.0
    for k, t in enumerate(times):
        x_o, xdot_o = sc.plant.x_o0 + rng.normal(scale=0.1, size=4), rng.normal(size=4)
        out = controller.step(t, x_o, xdot_o, q, theta_hat, lambda_I)
        if k % 20 and k < len(regular):
            continue
        x = x_ref(t)
        rounding = max(1e-12, 8 * np.finfo(float).eps * (k + 1))
        worst_x = max(worst_x, np.abs(controller.x_od - x).max() / scale(x) / rounding,
                      np.abs(x_o - out.e_o - x).max() / scale(x) / rounding)
        v = v_ref(t)[:, 0]
        worst_v = max(worst_v, np.abs(xdot_o - out.r + K_o @ out.e_o - v).max() / scale(v))
        assert controller.t == t
    assert worst_x <= 1 and worst_v <= 1e-12, (worst_x, worst_v)

    t, x_od = controller.t, controller.x_od
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="finite time"):
            controller.step(bad, sc.plant.x_o0, sc.plant.xdot_o0, q, theta_hat, lambda_I)
        assert controller.t == t and np.array_equal(controller.x_od, x_od)
    with pytest.raises(ValueError, match="not a clock's"):      # a clock's time, say
        controller.step(t + (MAX_GAP_PANELS + 1) * controller.panel_length, sc.plant.x_o0, sc.plant.xdot_o0, q,
                        theta_hat, lambda_I)
    assert controller.t == t and np.array_equal(controller.x_od, x_od)
    with pytest.raises(ValueError, match="x_o has non-finite entries"):
        controller.step(t + 0.3, np.full(4, np.nan), sc.plant.xdot_o0, q, theta_hat, lambda_I)
    with pytest.raises(ValueError, match=r"q must have shape \(2, 5\) \(one robot a row\), got \(5, 2\)"):
        controller.step(t + 0.3, sc.plant.x_o0, sc.plant.xdot_o0, q.T, theta_hat, lambda_I)
    assert controller.t == t and np.array_equal(controller.x_od, x_od)
    out = controller.step(t + 0.31, sc.plant.x_o0, sc.plant.xdot_o0, q, theta_hat, lambda_I)
    assert np.isfinite(out.tau).all()
    x = x_ref(t + 0.31)
    assert np.abs(controller.x_od - x).max() <= 8 * np.finfo(float).eps * (len(times) + 3) * scale(x)


# ---- buffers, copies, threads --------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_run():
    prepared = setup(load_scenario("paper", SHORT))
    return simulate(prepared)


def test_step_returns_its_own_arrays_and_the_bound_path_agrees(paper_run):
    """step() results survive later steps; :attr:`Controller.output` views hold the last
    step; writing the measurements into :attr:`Controller.input` and calling evaluate() gives
    exactly what step() gives; ϑ̂(0) is the set-up's."""
    res = paper_run
    a, b = Controller(res.setup.scenario), Controller(res.setup.scenario)
    assert np.array_equal(a.theta_hat0, res.setup.theta_hat0)
    assert len(a.theta_hat0) == len(res.structure.theta_names)
    first = a.step(*recorded(res, 100))
    kept = {name: np.copy(getattr(first, name)) for name in ("tau", "theta_hat_dot", "U_a", "U_b", "e_o", "r")}
    second = a.step(*recorded(res, 900))
    for name, value in kept.items():
        assert np.array_equal(getattr(first, name), value)
        assert not np.array_equal(getattr(second, name), value)
        assert np.array_equal(getattr(a.output, name), getattr(second, name))
    assert float(a.output.kappa) == second.kappa and isinstance(second.kappa, float)
    for k in (100, 900):
        t, x_o, xdot_o, q, theta_hat, lambda_I = recorded(res, k)
        b.input.x_o[:], b.input.xdot_o[:], b.input.q[:] = x_o, xdot_o, q
        b.input.theta_hat[:], b.input.lambda_I[:] = theta_hat, lambda_I
        b.evaluate(t)
    for name in kept:
        assert np.array_equal(getattr(b.output, name), getattr(second, name))
    # lists are accepted too (q as a list of rows); a flat q is not: nothing is reshaped
    t, x_o, xdot_o, q, theta_hat, lambda_I = recorded(res, 900)
    again = Controller(res.setup.scenario)
    again.step(*recorded(res, 100))
    with pytest.raises(ValueError, match=r"q must have shape \(2, 5\) \(one robot a row\), got \(10,\)"):
        again.step(t, list(x_o), list(xdot_o), q.ravel().tolist(), list(theta_hat), list(lambda_I))
    out = again.step(t, list(x_o), list(xdot_o), q.tolist(), list(theta_hat), list(lambda_I))
    assert np.array_equal(out.tau, second.tau)


def test_measurements_of_the_wrong_size_are_refused(paper_run):
    res = paper_run
    controller = Controller(res.setup.scenario)
    t, x_o, xdot_o, q, theta_hat, lambda_I = recorded(res, 10)
    for args, name in (((x_o[:3], xdot_o, q, theta_hat, lambda_I), "x_o"),
                       ((x_o, xdot_o[:1], q, theta_hat, lambda_I), "xdot_o"),
                       ((x_o, xdot_o, q[0], theta_hat, lambda_I), "q"),
                       ((x_o, xdot_o, q.T, theta_hat, lambda_I), "q"),
                       ((x_o, xdot_o, res.states["q"], theta_hat, lambda_I), "q"),     # all the records
                       ((x_o, xdot_o, "q", theta_hat, lambda_I), "q"),
                       ((x_o, xdot_o, q, theta_hat, np.full_like(lambda_I, np.inf)), "lambda_I has non-finite"),
                       ((x_o, xdot_o, q, theta_hat[:-1], lambda_I), "theta_hat"),
                       ((x_o, xdot_o, q, theta_hat, np.append(lambda_I, 0.0)), "lambda_I")):
        with pytest.raises(ValueError, match=name if " " in name else f"{name} must"):
            controller.step(t, *args)
    assert controller.t == 0.0                     # nothing was stepped


def test_controllers_on_two_threads_equal_serial(paper_run):
    """Two controllers of one set-up, stepped at once on two threads, give what each gives
    alone: no buffer is shared."""
    res = paper_run
    orders = [range(len(res.t)), range(len(res.t) - 1, -1, -1)]

    def drive(controller, order, out, barrier=None):
        if barrier is not None:
            barrier.wait()
        out.extend(controller.step(*recorded(res, k)).tau for k in order)

    serial = []
    for order in orders:
        serial.append([])
        drive(Controller(res.setup.scenario), order, serial[-1])
    controllers = [Controller(res.setup.scenario) for _ in orders]
    together, barrier = [[], []], threading.Barrier(2)
    threads = [threading.Thread(target=drive, args=(c, o, out, barrier))
               for c, o, out in zip(controllers, orders, together)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for alone, parallel in zip(serial, together):
        assert len(parallel) == len(alone)
        assert all(np.array_equal(x, y) for x, y in zip(alone, parallel))
