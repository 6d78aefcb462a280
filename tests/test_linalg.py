"""The unrolled SX linear algebra of the closed loop against numpy (MODEL §5: κ exact)."""
import casadi as ca
import numpy as np
import pytest

from coopctl.linalg import (cholesky_solve, condition_number, largest_eigenvalue, round_robin,
                            spectral_norm, symmetric_eigenvalues, symmetric_triple_product)

A = ca.SX.sym("A", 4, 4)
B = ca.SX.sym("B", 4, 2)
SYM = (A + A.T) / 2
FUNCTIONS = ca.Function("f", [A, B], [symmetric_eigenvalues(SYM), largest_eigenvalue(SYM), spectral_norm(A),
                                      condition_number(A), cholesky_solve(ca.mtimes(A.T, A) + ca.SX.eye(4), B),
                                      symmetric_triple_product(A, SYM)])


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6, 7])
def test_round_robin_covers_every_pair_once_in_disjoint_rounds(n):
    rounds = round_robin(n)
    pairs = [pq for r in rounds for pq in r]
    assert sorted(pairs) == [(p, q) for p in range(n) for q in range(p + 1, n)]
    for r in rounds:
        assert len({i for pq in r for i in pq}) == 2 * len(r)


def test_against_numpy_including_near_degenerate_eigenvalues():
    rng = np.random.default_rng(80)
    for k in range(600):
        Q, _ = np.linalg.qr(rng.normal(size=(4, 4)))
        ev = rng.normal(size=4) * 10 ** rng.uniform(-3, 3)
        if k % 3 == 0:
            ev[1] = ev[0] * (1 + 1e-12)
        if k % 5 == 0:
            ev[2] = ev[3]
        M = Q @ np.diag(ev) @ Q.T
        G = rng.normal(size=(4, 4))
        rhs = rng.normal(size=(4, 2))
        values, lmax, norm, cond, solved, triple = FUNCTIONS(M, rhs)
        assert np.allclose(np.sort(np.array(values).ravel()), np.sort(ev), rtol=0, atol=1e-14 * np.abs(ev).max())
        assert np.isclose(float(lmax), ev.max(), rtol=0, atol=1e-14 * np.abs(ev).max())
        values, lmax, norm, cond, solved, triple = FUNCTIONS(G, rhs)
        assert np.isclose(float(norm), np.linalg.norm(G, 2), rtol=1e-13)
        assert np.isclose(float(cond), np.linalg.cond(G), rtol=1e-9 * np.linalg.cond(G) ** 2)
        assert np.allclose(np.array(solved), np.linalg.solve(G.T @ G + np.eye(4), rhs), rtol=1e-10, atol=1e-12)
        S = (G + G.T) / 2
        assert np.allclose(np.array(triple), G.T @ S @ G, rtol=1e-13, atol=1e-13)
