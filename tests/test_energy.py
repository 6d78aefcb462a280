"""Energy balance of a free robot under random torques: d/dt(T + V) = ζ̇ᵀ(u − d¹) (MODEL §7).

The reduced dynamics M¹ζ̈ + C¹ζ̇ + G¹ + d¹ = B¹τ are integrated with RK4 together with the
work done; the energy is computed from the kinetic and potential energy kernels, which come
straight from the bodies' T and V, not from M¹."""
import numpy as np

from conftest import free_robot_rollout, random_parameters


def _energy(rob, p, q, zeta_dot):
    return (rob.kinetic_energy(q, rob.H_bar(q) @ zeta_dot, p)[0]
            + rob.potential_energy(q, p)[0])


def test_energy_balance_under_random_torques_and_disturbances(robot):
    """Energy gained (the project's own T and V kernels) equals the work done along an RK4 run
    of M¹, C¹, G¹. Not independent of the derivation (T, V and M, C, G come from the same
    bodies); tests/test_dynamics_oracle.py repeats it with Pinocchio's T and V."""
    rng = np.random.default_rng(30)
    for _ in range(6):
        p = random_parameters(robot, rng)
        q0 = np.array([*rng.uniform(-1, 1, 2), np.pi / 2 + rng.uniform(-0.3, 0.3),
                       *rng.uniform(-np.pi, np.pi, 2)])
        zeta0 = rng.normal(scale=0.5, size=4)
        a, b, w = rng.normal(size=4), rng.normal(size=4), rng.uniform(1, 5)
        d = rng.normal(scale=0.3, size=5)
        end = free_robot_rollout(robot, p, q0, zeta0, lambda t: a + b * np.sin(w * t), d, duration=0.4)
        gained = _energy(robot, p, end[:5], end[5:9]) - _energy(robot, p, q0, zeta0)
        work = end[9]
        # RK4 at dt = 1e-3 over 0.4 s: measured ≤ 2e-13 of the energy
        assert abs(gained - work) < 1e-11 * max(1.0, abs(work), abs(_energy(robot, p, q0, zeta0)))
        assert abs(work) > 1e-3   # the test has teeth: energy did change
