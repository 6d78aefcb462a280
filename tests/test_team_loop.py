"""The closed loop built robot by robot — per-robot functions called once per robot (or
inlined when called once), the internal-force basis applied block by block, the force
loop on the blocks of K_f — against the dense formulas of MODEL §3–§5 in numpy, at random
states of teams of 2 (the paper's grasps), 3, 5 and 16 robots and of the mixed team; and
its size linear in the team."""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from conftest import random_parameters, relative_error
from reference_loop import blockdiag
from teams import team_grasps, write_team_scenario
from test_object import _random_grasp, documented_internal_force_basis
from coopctl.dynamics.task import PLANAR4
from coopctl.control.structure import force_gain_blocks, structure_of
from coopctl.sim.closed_loop import ClosedLoopStructure, closed_loop_structure
from coopctl.symbolic.compiled import executed_instructions
from coopctl.dynamics.base_set import random_coupled_state
from coopctl.dynamics.grasps import ObjectGrasps, spec_lever_arms
from coopctl.dynamics.team import Team
from coopctl.model.robot import load_robot
from coopctl.symbolic.kernel import Kernel
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.sim.simulate import simulate

SAMPLES = 12


class DenseLoop:
    """The closed loop at one (t, s, u, P) written out with the paper's dense matrices in
    numpy, from the compiled robot and object kernels: L_i = J_ie⁻¹J_io, ℳ, 𝒞ẋ_o, 𝒢, 𝒟 of
    (10), 𝒴 as a matrix over the full coupled set, (J_oᵀ)⁺ = J_o(J_oᵀJ_o)⁻¹, W of its
    documented construction (MODEL §2's table for the paper's grasps), M*, C*, G* and
    Z = (WᵀJ_eM*⁻¹J_eᵀW)⁻¹WᵀJ_eM*⁻¹ of (11), λ_I⁰ = Z(U_a − C*ẋ_o − G* − D), the loop
    e_I = (I + K_f)⁻¹(λ_I⁰ + F) by a dense solve, U_b = λ_Id − K_f e_I + F,
    U = U_a + J_eᵀWU_b, τ_i = (B¹_i)⁻¹u_i. Nothing of coopctl's coupled system, control
    law or closed loop is used but the layouts, the coupled base set's kept columns and the
    desired motion."""

    def __init__(self, structure: ClosedLoopStructure):
        self.st = structure
        self.team, self.grasps = structure.team, structure.grasps
        t, p = ca.SX.sym("t"), ca.SX.sym("p", structure.parameter_layout.blocks["desired"][1][0])
        self.desired = ca.Function("desired", [t, p], list(structure.desired.symbolic(t, p)))

    def dynamics(self, x_o, xdot_o, qs, params, p_o, disturbances):
        obj = self.team.robots[0].object
        out = {"L": [], "L_dot": [], "M1": [], "C1": [], "G1": [], "d1": [], "J_e": [], "J_o": []}
        for rob, q, g, p, d in zip(self.team.robots, qs, self.grasps, params, disturbances):
            J_e, J_o = rob.J_e(q), obj.J_io(x_o, g)
            L = np.linalg.solve(J_e, J_o)
            zd = L @ xdot_o
            L_dot = np.linalg.solve(J_e, obj.J_io_dot(x_o, xdot_o, g) - rob.J_e_dot(q, zd) @ L)
            for name, value in (("L", L), ("L_dot", L_dot), ("M1", rob.M1(q, p)), ("C1", rob.C1(q, zd, p)),
                                ("G1", rob.G1(q, p)), ("d1", rob.H_bar(q).T @ d), ("J_e", J_e), ("J_o", J_o)):
                out[name].append(value)
        L, Ld, M, C, G, d1 = (out[k] for k in ("L", "L_dot", "M1", "C1", "G1", "d1"))
        out["M"] = obj.M_o(p_o) + sum(Li.T @ Mi @ Li for Li, Mi in zip(L, M))
        out["Cx"] = obj.C_o(xdot_o, p_o) @ xdot_o + sum(
            Li.T @ (Mi @ Ldi + Ci @ Li) @ xdot_o for Li, Ldi, Mi, Ci in zip(L, Ld, M, C))
        out["G"] = obj.G_o(p_o) + sum(Li.T @ Gi for Li, Gi in zip(L, G))
        out["D"] = sum(Li.T @ di for Li, di in zip(L, d1))
        J_o, J_e = np.vstack(out["J_o"]), blockdiag(out["J_e"])
        LT_pinv = J_e.T @ J_o @ np.linalg.inv(J_o.T @ J_o)
        M_o = obj.M_o(p_o)
        out["LT_pinv"], out["J_e_stacked"] = LT_pinv, J_e
        out["M_star"] = blockdiag(M) + LT_pinv @ M_o @ LT_pinv.T
        out["C_star_x"] = np.concatenate([Mi @ Ldi @ xdot_o + Ci @ Li @ xdot_o
                                          for Li, Ldi, Mi, Ci in zip(L, Ld, M, C)]) \
            + LT_pinv @ obj.C_o(xdot_o, p_o) @ xdot_o
        out["G_star"] = np.concatenate(G) + LT_pinv @ obj.G_o(p_o)
        out["D_stacked"] = np.concatenate(d1)
        return out

    def W(self, x_o) -> np.ndarray:
        lever = spec_lever_arms(self.grasps)
        if lever is not None:
            return self.team.robots[0].object.W(x_o, lever)
        return documented_internal_force_basis(x_o, self.grasps)

    def Z(self, dyn, W):
        JW = dyn["J_e_stacked"].T @ W
        Minv = np.linalg.inv(dyn["M_star"])
        return np.linalg.solve(JW.T @ Minv @ JW, JW.T @ Minv)

    def evaluate(self, t, s, u, P) -> dict[str, np.ndarray]:
        st, team = self.st, self.team
        S = st.state_layout.unpack(s[None])
        Q = st.parameter_layout.unpack(P[None])
        x_o, xdot_o, theta_hat, x_od = S["x_o"][0], S["xdot_o"][0], S["theta_hat"][0], S["x_od"][0]
        qs = list(S["q"][0])
        m, n_q = team.m, team.robots[0].dims.coordinates
        dist = Q["disturbance"][0]
        d = [dist[i, :n_q] + dist[i, n_q:2 * n_q] * np.sin(dist[i, 2 * n_q] * t + dist[i, 2 * n_q + 1])
             for i in range(m)]
        plant = self.dynamics(x_o, xdot_o, qs, list(Q["robot_true"][0]), u, d)
        xdot_od, xddot_od = (np.array(v).ravel() for v in self.desired(t, Q["desired"][0]))
        K_o, K_p, K_f = Q["K_o"][0], Q["K_p"][0], Q["K_f"][0]
        e_o, e_dot = x_o - x_od, xdot_o - xdot_od
        xdot_or, xddot_or, r = xdot_od - K_o @ e_o, xddot_od - K_o @ e_dot, e_dot + K_o @ e_o
        # 𝒴 over the full coupled set as a matrix, then its kept columns
        blocks = [np.zeros((4, rob.dims.base)) for rob in team.models]
        for i, (rob, q) in enumerate(zip(team.robots, qs)):
            L, Ld = plant["L"][i], plant["L_dot"][i]
            Y = rob.Y(q, L @ xdot_o, L @ xdot_or, L @ xddot_or + Ld @ xdot_or)
            blocks[team.group[i]] += L.T @ Y
        biases = [L.T @ team.robots[i].H_bar(qs[i]).T for i, L in enumerate(plant["L"])]
        Y_full = np.hstack([*blocks, team.robots[0].object.Y_o(xddot_or), *biases])
        Y_base = Y_full[:, list(st.base.kept)]
        LT_U_a = -K_p @ r + Y_base @ theta_hat
        xddot_o = np.linalg.solve(plant["M"], LT_U_a - plant["Cx"] - plant["G"] - plant["D"])
        U_a = plant["LT_pinv"] @ LT_U_a
        W = self.W(x_o)
        lambda_0 = self.Z(plant, W) @ (U_a - plant["C_star_x"] - plant["G_star"] - plant["D_stacked"])
        F, kappa = np.zeros(st.n_lambda), 0.0
        if st.kappa != "off":
            nominal = self.dynamics(x_o, xdot_o, qs, list(Q["robot_nominal"][0]), Q["object_nominal"][0],
                                    [np.zeros(n_q)] * m)
            Z_hat = self.Z(nominal, W)
            if st.kappa == "paper":
                kappa = np.linalg.eigvalsh(nominal["M"]).max() * np.linalg.norm(Z_hat @ nominal["LT_pinv"], 2)
                F = -kappa * xddot_od
            else:
                F = -Z_hat @ (U_a - nominal["C_star_x"] - nominal["G_star"])
        lambda_Id = Q["lambda_Id"][0]
        e_I = np.linalg.solve(np.eye(st.n_lambda) + K_f, lambda_0 + F)
        U = U_a + plant["J_e_stacked"].T @ W @ (lambda_Id - K_f @ e_I + F)
        tau = [np.linalg.solve(rob.B1(q), U[4 * i:4 * i + 4]) for i, (rob, q) in enumerate(zip(team.robots, qs))]
        gamma = Q["gamma"][0]
        return {"M": plant["M"], "Cx": plant["Cx"], "G": plant["G"], "D": plant["D"], "xddot_o": xddot_o,
                "theta_hat_dot": -gamma * (Y_base.T @ r), "lambda_I": lambda_Id + e_I,
                "tau": np.stack(tau), "kappa": kappa,
                "q_dot": np.stack([rob.H_bar(q) @ L @ xdot_o for rob, q, L
                                          in zip(team.robots, qs, plant["L"])])}


def _team(case: str, tmp_path_factory) -> tuple[Team, list, object]:
    """(team, grasps, scenario) of a test case: ``team_m`` or ``mixed``."""
    if case == "mixed":
        sc = load_scenario("mixed_team")
    else:
        sc = load_scenario(write_team_scenario(tmp_path_factory.mktemp(case), int(case.split("_")[1]), 1.0))
    team = Team(tuple(load_robot(r.model, r.robot_file) for r in sc.controller.robots))
    return team, [r.grasp for r in sc.controller.robots], sc


def _random_values(structure, sc, rng, dense_gain: bool) -> np.ndarray:
    """P with random true and nominal parameters per robot, random gains (K_f dense and
    random, or the scenario's diagonal one), random disturbances and Γ."""
    layout, team, n = structure.parameter_layout, structure.team, structure.n_lambda
    P = structure.parameters(sc.controller, sc.plant)
    values = layout.unpack(P[None])
    A = rng.normal(size=(n, n))
    K_f = (A @ A.T + n * np.eye(n)) * 50 if dense_gain else np.diag(rng.uniform(100, 6000, n))

    def spd(k):
        B = rng.normal(size=(k, k))
        return B @ B.T + k * np.eye(k)
    new = {"robot_true": np.stack([random_parameters(rob, rng) for rob in team.robots]),
           "robot_nominal": np.stack([random_parameters(rob, rng) for rob in team.robots]),
           "object_nominal": rng.uniform(0.5, 3.0, 2), "K_p": spd(4) * 10, "K_o": spd(4), "K_f": K_f,
           "force_loop": np.linalg.inv(np.eye(n) + K_f), "gamma": rng.uniform(0, 2, len(structure.base.kept)),
           "lambda_Id": rng.normal(size=n) * 5,
           "disturbance": np.hstack([rng.normal(size=(team.m, 2 * team.robots[0].dims.coordinates)),
                                     rng.uniform(0.5, 2, (team.m, 1)), rng.uniform(0, 6, (team.m, 1))])}
    return layout.pack({name: new.get(name, value[0]) for name, value in values.items()})


def _random_state(structure, sc, rng) -> tuple[float, np.ndarray, np.ndarray]:
    x_o, qs = random_coupled_state(structure.team, structure.grasps, rng)
    s = structure.initial_state(sc.controller, sc.plant, qs)
    values = structure.state_layout.unpack(s[None])
    values = {name: value[0] for name, value in values.items()}
    values.update(x_o=x_o, xdot_o=rng.normal(size=4), x_od=x_o + 0.2 * rng.normal(size=4),
                  theta_hat=values["theta_hat"] + rng.normal(size=values["theta_hat"].shape))
    return rng.uniform(0, 10), structure.state_layout.pack(values), rng.uniform(0.2, 5.0, 2)


CASES = [("team_2", "paper"), ("team_2", "model"), ("team_2", "off"), ("team_3", "off"),
         ("team_5", "model"), ("team_16", "off"), ("team_16", "model"), ("mixed", "paper"), ("mixed", "model")]


@pytest.mark.parametrize("case, kappa", CASES)
@pytest.mark.parametrize("dense_gain", [False, True], ids=["diagonal K_f", "dense K_f"])
def test_structured_loop_equals_the_dense_formulas(case, kappa, dense_gain, tmp_path_factory):
    """ℳ, 𝒞ẋ_o, 𝒢, 𝒟, ẍ_o, q̇ and ϑ̂̇ of the state derivative, λ_I, τ and κ of the recorded
    outputs equal :class:`DenseLoop`'s at random closed-chain states, parameters, gains
    (K_f diagonal: the loop compiled for its blocks of one; dense: for one block),
    disturbances and estimates (CasADi's evaluator, no compilation)."""
    team, grasps, sc = _team(case, tmp_path_factory)
    blocks = None if dense_gain else force_gain_blocks(np.eye(4 * (team.m - 1)))
    structure = closed_loop_structure(structure_of(team, grasps, kappa, sc.controller.desired, blocks))
    reference = DenseLoop(structure)
    inputs, (s, u, P) = structure.symbols()
    motion = structure.motion(inputs[0], s, u, P, "state")
    model = ca.Function("model", inputs, [motion.plant.inertia, motion.plant.force])
    rng = np.random.default_rng(2 * CASES.index((case, kappa)) + int(dense_gain))   # the same samples every run
    for _ in range(SAMPLES):
        P_value = _random_values(structure, sc, rng, dense_gain)
        t, s_value, u_value = _random_state(structure, sc, rng)
        ref = reference.evaluate(t, s_value, u_value, P_value)
        M, force = (np.array(v) for v in model(t, s_value, u_value, P_value))
        assert relative_error(M, ref["M"]) < 1e-12
        assert relative_error(force.ravel(), ref["Cx"] + ref["G"] + ref["D"]) < 1e-12
        # 𝒢 alone at rest without disturbance, 𝒞ẋ_o by the difference with the moving state
        still = structure.state_layout.unpack(s_value[None])
        still = {name: value[0] for name, value in still.items()} | {"xdot_o": np.zeros(4)}
        calm = structure.parameter_layout.unpack(P_value[None])
        calm = {name: value[0] for name, value in calm.items()} | {"disturbance": np.zeros_like(calm["disturbance"][0])}
        calm_P = structure.parameter_layout.pack(calm)
        G = np.array(model(t, structure.state_layout.pack(still), u_value, calm_P)[1]).ravel()
        Cx_plus_G = np.array(model(t, s_value, u_value, calm_P)[1]).ravel()
        assert relative_error(G, ref["G"]) < 1e-12
        assert relative_error(Cx_plus_G - G, ref["Cx"]) < 1e-12
        s_dot = structure.state_layout.unpack(np.array(structure.rhs_state(t, s_value, u_value, P_value)).T)
        assert relative_error(s_dot["xdot_o"][0], ref["xddot_o"]) < 1e-12
        assert relative_error(s_dot["q"][0], ref["q_dot"]) < 1e-12
        assert relative_error(s_dot["theta_hat"][0], ref["theta_hat_dot"]) < 1e-12
        y = structure.output_layout.unpack(np.array(structure.outputs_function(t, s_value, u_value, P_value)).T)
        assert relative_error(y["xddot_o"][0], ref["xddot_o"]) < 1e-12
        assert relative_error(y["lambda_I"][0], ref["lambda_I"]) < 1e-12
        assert relative_error(y["tau"][0], ref["tau"]) < 1e-12
        assert relative_error(y["kappa"][0], [ref["kappa"]]) < 1e-12


@pytest.mark.parametrize("m", [2, 3, 5, 16])
def test_internal_force_basis_applied_block_by_block(paper, m):
    """ObjectGrasps' coordinates −(WᵀW)⁻¹WᵀF_e, wrenches Wλ and distribution (J_oᵀ)⁺f,
    computed robot by robot with 4×4 systems, equal the dense products with W of its
    documented construction, at random grasp sets (off the long axis for m = 2) and poses."""
    rng = np.random.default_rng(40 + m)
    x_o, lam, f = ca.SX.sym("x_o", 4), ca.SX.sym("lam", 4 * (m - 1)), ca.SX.sym("f", 4)
    F = ca.SX.sym("F", 4 * m, 2)
    for _ in range(4):
        grasps = [_random_grasp(rng) for _ in range(m)]
        assert spec_lever_arms(grasps) is None
        obj = ObjectGrasps(PLANAR4, paper.symbolic, x_o, grasps)
        blocks = [F[4 * i:4 * i + 4, :] for i in range(m)]
        function = ca.Function("ops", [x_o, F, lam, f], [obj.internal_force_coordinates(blocks),
                                                         ca.vertcat(*obj.internal_wrenches(lam)),
                                                         ca.vertcat(*obj.distribution(f))])
        for _ in range(10):
            x = np.array([*rng.uniform(-2, 2, 3), rng.uniform(-np.pi, np.pi)])
            F_value, lam_value, f_value = rng.normal(size=(4 * m, 2)), rng.normal(size=4 * (m - 1)), rng.normal(size=4)
            W = documented_internal_force_basis(x, grasps)
            J_o = np.vstack([paper.object.J_io(x, g) for g in grasps])
            coordinates, wrenches, distribution = (np.array(v) for v in function(x, F_value, lam_value, f_value))
            assert relative_error(coordinates, -np.linalg.solve(W.T @ W, W.T @ F_value)) < 1e-12
            assert relative_error(wrenches.ravel(), W @ lam_value) < 1e-12
            assert relative_error(distribution.ravel(), J_o @ np.linalg.solve(J_o.T @ J_o, f_value)) < 1e-12


def test_the_loop_grows_linearly_with_the_team(paper, tmp_path):
    """The operations of one state derivative and one evaluation of the outputs, and the
    distinct functions in the generated code, for teams of 4, 8 and 16 robots: each robot
    adds the same operations (a term of m² — a dense W, (WᵀW)⁻¹, a dense K_f — would double
    the increment from 8 to 16), and the per-robot functions are one per model and call
    size, whatever m."""
    counts = {}
    for m in (4, 8, 16):
        sc = load_scenario(write_team_scenario(tmp_path, m, 1.0))
        structure = closed_loop_structure(structure_of(Team((paper,) * m), team_grasps(m), "off", sc.controller.desired,
                                                       force_gain_blocks(sc.controller.gains.K_f)))
        counts[m] = [executed_instructions(structure.rhs_state), executed_instructions(structure.outputs_function)]
        assert sorted({function for function, _ in structure.robot_calls}) == [0]
        assert [len(robots) for _, robots in structure.robot_calls] == [2] * (m // 2)
    for state_or_outputs in range(2):
        step_8 = (counts[8][state_or_outputs] - counts[4][state_or_outputs]) / 4
        step_16 = (counts[16][state_or_outputs] - counts[8][state_or_outputs]) / 8
        assert abs(step_16 - step_8) <= 0.02 * step_8, counts


def test_force_gain_blocks():
    """The blocks of K_f are the connected components of its nonzeros; a structure stores
    only their entries, and refuses the values of a K_f with entries outside them."""
    assert force_gain_blocks(5.0 * np.eye(3)) == ((0,), (1,), (2,))
    K = np.eye(6)
    K[0, 3] = K[3, 0] = K[4, 5] = K[5, 4] = K[5, 1] = K[1, 5] = 0.1
    assert force_gain_blocks(K) == ((0, 3), (1, 4, 5), (2,))
    assert force_gain_blocks(np.ones((4, 4))) == ((0, 1, 2, 3),)
    sc = load_scenario("paper")
    team = Team(tuple(load_robot(r.model, r.robot_file) for r in sc.controller.robots))
    structure = closed_loop_structure(structure_of(team, [r.grasp for r in sc.controller.robots], sc.controller.kappa, sc.controller.desired,
                                                   force_gain_blocks(sc.controller.gains.K_f)))
    layout = structure.parameter_layout
    assert layout.slice("K_f").stop - layout.slice("K_f").start == 4
    P = layout.unpack(structure.parameters(sc.controller, sc.plant)[None])
    assert np.array_equal(P["K_f"][0], sc.controller.gains.K_f)
    assert np.allclose(P["force_loop"][0], np.linalg.inv(np.eye(4) + sc.controller.gains.K_f), rtol=1e-15, atol=0)
    dense = sc.with_changes(controller=sc.controller.with_changes(
        gains=replace(sc.controller.gains, K_f=sc.controller.gains.K_f + 1.0)))
    with pytest.raises(ValueError, match="outside the block's sparsity"):
        structure.parameters(dense.controller, dense.plant)


def test_compiled_team_calls_equal_the_evaluator(tmp_path):
    """A team of five (two calls of the two-robot function, one inlined single): the
    compiled state derivative and outputs equal CasADi's evaluation of the same functions at
    random states, and a short run keeps the chain closed."""
    sc = load_scenario(write_team_scenario(tmp_path, 5, 0.5), {"controller": {"kappa": "model"}})
    prepared = setup(sc)
    structure = prepared.structure
    assert [len(robots) for _, robots in structure.robot_calls] == [2, 2, 1]
    compiled = {name: Kernel(structure.compiled[name]) for name in ("rhs_state", "outputs")}
    rng = np.random.default_rng(45)
    for _ in range(SAMPLES):
        t, s_value, u_value = _random_state(structure, sc, rng)
        for name, function in (("rhs_state", structure.rhs_state), ("outputs", structure.outputs_function)):
            expected = np.array(function(t, s_value, u_value, prepared.parameters)).ravel()
            got = compiled[name](t, s_value, u_value, prepared.parameters)
            # at a random state the statics may unload a wheel: μ = ∞ in both (MODEL §10)
            infinite = np.isinf(expected)
            assert np.array_equal(got[infinite], expected[infinite])
            assert relative_error(got[~infinite], expected[~infinite]) < 1e-14
    result = simulate(prepared)
    assert result.completed, result.message
    assert result.metrics["max_closure_residual"] < 1e-9
