"""Energy balance of a free robot under random torques: d/dt(T + V) = ζ̇ᵀ(u − d¹) (MODEL §7).

The reduced dynamics M¹ζ̈ + C¹ζ̇ + G¹ + d¹ = B¹τ are integrated with RK4 together with the
work done; the energy is computed from the kinetic and potential energy kernels, which come
straight from the bodies' T and V, not from M¹."""
import numpy as np

from conftest import random_parameters


def _simulate(rob, p, q0, zeta0, tau, d, duration=0.4, dt=1e-3):
    def rhs(t, s):
        q, zeta_dot = s[:5], s[5:9]
        u = rob.B1(q) @ tau(t)
        d1 = rob.H_bar(q).T @ d
        zeta_ddot = np.linalg.solve(rob.M1(q, p),
                                    u - rob.C1(q, zeta_dot, p) @ zeta_dot - rob.G1(q, p) - d1)
        return np.concatenate([rob.H_bar(q) @ zeta_dot, zeta_ddot, [zeta_dot @ (u - d1)]])

    s, t = np.concatenate([q0, zeta0, [0.0]]), 0.0
    for _ in range(int(round(duration / dt))):
        k1 = rhs(t, s)
        k2 = rhs(t + dt / 2, s + dt / 2 * k1)
        k3 = rhs(t + dt / 2, s + dt / 2 * k2)
        k4 = rhs(t + dt, s + dt * k3)
        s, t = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + dt
    return s


def _energy(rob, p, q, zeta_dot):
    return (rob.kinetic_energy(q, rob.H_bar(q) @ zeta_dot, p)[0]
            + rob.potential_energy(q, p)[0])


def test_energy_balance_under_random_torques_and_disturbances(robot):
    rng = np.random.default_rng(30)
    for _ in range(6):
        p = random_parameters(robot, rng)
        q0 = np.array([*rng.uniform(-1, 1, 2), np.pi / 2 + rng.uniform(-0.3, 0.3),
                       *rng.uniform(-np.pi, np.pi, 2)])
        zeta0 = rng.normal(scale=0.5, size=4)
        a, b, w = rng.normal(size=4), rng.normal(size=4), rng.uniform(1, 5)
        d = rng.normal(scale=0.3, size=5)
        end = _simulate(robot, p, q0, zeta0, lambda t: a + b * np.sin(w * t), d)
        gained = _energy(robot, p, end[:5], end[5:9]) - _energy(robot, p, q0, zeta0)
        work = end[9]
        assert abs(gained - work) < 1e-8 * max(1.0, abs(work), abs(_energy(robot, p, q0, zeta0)))
        assert abs(work) > 1e-3   # the test has teeth: energy did change
