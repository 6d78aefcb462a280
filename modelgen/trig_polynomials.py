"""Exact polynomial algebra in which every angle enters through its cosine and sine.

Every quantity of the model (poses, energies, M, C, G, Jacobians, regressors) is a
polynomial in the coordinates, in ``cos q_k, sin q_k`` of the angular ones (and, for the
paper's quasi-velocities, ``csc θ = 1/sin θ``), in velocities and in the inertial
parameters, with rational coefficients. Working in a sparse polynomial ring
(``sympy.polys.rings``) instead of with general sympy expressions makes the derivation
fast, and reducing every result to a normal form modulo ``sin² + cos² = 1`` makes it
small and canonical: a quantity that does not depend on an angle (the reduced model of
the unicycle parametrisation does not depend on the heading, by planar invariance) comes
out free of that angle's cosine and sine without being told.

Derivatives follow the chain rule: ``∂/∂q_k = ∂/∂q_k|raw + cos q_k ∂/∂sin q_k
− sin q_k ∂/∂cos q_k − cos q_k csc² q_k ∂/∂csc q_k``.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp
from sympy.polys.rings import PolyElement, ring

Poly = PolyElement
Array = np.ndarray  # numpy arrays of ring elements (dtype=object): @, .T, slicing


@dataclass(frozen=True)
class AngleGenerators:
    """The ring generators standing for cos q, sin q and csc q = 1/sin q of an angle q."""

    cos: str
    sin: str
    csc: str


class TrigPolynomialRing:
    """The ring QQ[coordinates, cos/sin/csc of the angular ones, other variables]."""

    def __init__(self, coordinates: Sequence[str], angles: Iterable[str],
                 variables: Sequence[str]):
        self.coordinates = tuple(coordinates)
        self.angles = {a: AngleGenerators(f"cos({a})", f"sin({a})", f"csc({a})")
                       for a in angles}
        unknown = set(self.angles) - set(self.coordinates)
        if unknown:
            raise ValueError(f"angles {sorted(unknown)} are not coordinates")
        trig = [name for g in self.angles.values() for name in (g.cos, g.sin, g.csc)]
        self.names = (*self.coordinates, *trig, *variables)
        self.ring, *generators = ring([sp.Symbol(n, real=True) for n in self.names], sp.QQ)
        self._gen = dict(zip(self.names, generators))
        self._index = {n: i for i, n in enumerate(self.names)}

    # ---- building blocks -------------------------------------------------------------
    def gen(self, name: str) -> Poly:
        return self._gen[name]

    def gens(self, names: Iterable[str]) -> Array:
        return np.array([self._gen[n] for n in names], dtype=object)

    def cos(self, angle: str) -> Poly:
        return self._gen[self.angles[angle].cos]

    def sin(self, angle: str) -> Poly:
        return self._gen[self.angles[angle].sin]

    def csc(self, angle: str) -> Poly:
        return self._gen[self.angles[angle].csc]

    def const(self, value: float | int | str) -> Poly:
        """An exact constant; floats are read as the decimal they print as (0.3 is 3/10)."""
        return self.ring(sp.Rational(repr(value)) if isinstance(value, float) else sp.Rational(value))

    def vector(self, *items: Poly | int | str) -> Array:
        """A 1-D array of ring elements; numbers and exact decimal strings become constants."""
        return np.array([i if isinstance(i, PolyElement) else self.const(i) for i in items],
                        dtype=object)

    def zeros(self, *shape: int) -> Array:
        out = np.empty(shape, dtype=object)
        out.fill(self.ring.zero)
        return out

    def eye(self, n: int) -> Array:
        out = self.zeros(n, n)
        for i in range(n):
            out[i, i] = self.ring.one
        return out

    # ---- normal form ---------------------------------------------------------------
    def reduce(self, p: Poly) -> Poly:
        """Normal form modulo sin² + cos² = 1 and sin · csc = 1, per angle:

        - without csc: sinⁿ → sin^(n mod 2) (1 − cos²)^(n div 2), basis {cosᵏ, sin cosᵏ};
        - with csc anywhere in p (the paper's quasi-velocities): cosⁿ → cos^(n mod 2)
          (1 − sin²)^(n div 2) and sinᵃ cscᵇ → sin^(a−b) or csc^(b−a): the Laurent basis
          {sinᵏ, cos sinᵏ, k ∈ ℤ}.

        Both are unique representations, so equal functions give equal polynomials."""
        ring_ = self.ring
        angles = [(self._index[g.sin], self._index[g.cos], self._index[g.csc])
                  for g in self.angles.values()]
        monoms = list(p.itermonoms())
        laurent = [any(m[i_csc] for m in monoms) for _, _, i_csc in angles]

        def cancelled(exps: list[int]) -> None:
            for i_sin, _, i_csc in angles:
                common = min(exps[i_sin], exps[i_csc])
                exps[i_sin] -= common
                exps[i_csc] -= common

        result = ring_.zero
        for monom, coeff in p.iterterms():
            exps = list(monom)
            cancelled(exps)
            factor = ring_.one
            for (i_sin, i_cos, _), use_laurent in zip(angles, laurent):
                reduced, other = (i_cos, i_sin) if use_laurent else (i_sin, i_cos)
                half, exps[reduced] = divmod(exps[reduced], 2)
                if half:
                    factor *= (ring_.one - ring_.gens[other] ** 2) ** half
            result += factor.mul_term((tuple(exps), coeff))
        if not any(laurent):
            return result
        final = ring_.zero
        for monom, coeff in result.iterterms():
            exps = list(monom)
            cancelled(exps)
            final += ring_({tuple(exps): coeff})
        return final

    def reduce_all(self, arr: Array) -> Array:
        return np.vectorize(self.reduce, otypes=[object])(arr)

    def reciprocal_of_term(self, p: Poly) -> Poly | None:
        """1/p for a single term c · Π sinᵃ cscᵇ (csc θ = 1/sin θ), else None."""
        if len(p) != 1:
            return None
        (monom, coeff), = p.iterterms()
        swap = {}
        for g in self.angles.values():
            swap[self._index[g.sin]] = self._index[g.csc]
            swap[self._index[g.csc]] = self._index[g.sin]
        exps = [0] * len(monom)
        for i, e in enumerate(monom):
            if e and i not in swap:
                return None
            if e:
                exps[swap[i]] = e
        return self.ring({tuple(exps): 1 / coeff})

    # ---- calculus ------------------------------------------------------------------
    def diff(self, p: Poly, variable: str) -> Poly:
        """∂p/∂variable, through cos, sin and csc when the variable is an angle."""
        out = p.diff(self._gen[variable])
        if variable in self.angles:
            g = self.angles[variable]
            c, s, k = self._gen[g.cos], self._gen[g.sin], self._gen[g.csc]
            out += p.diff(s) * c - p.diff(c) * s - p.diff(k) * c * k ** 2
        return self.reduce(out)

    def jacobian(self, vector: Array, variables: Sequence[str]) -> Array:
        vector = np.asarray(vector, dtype=object).reshape(-1)
        out = self.zeros(len(vector), len(variables))
        for i, p in enumerate(vector):
            for j, v in enumerate(variables):
                out[i, j] = self.diff(p, v)
        return out

    def time_derivative(self, arr: Array, rates: Mapping[str, Poly]) -> Array:
        """d/dt along coordinate rates ``{q_k: q̇_k}`` (as ring elements)."""
        arr = np.asarray(arr, dtype=object)
        out = self.zeros(*arr.shape)
        for index, p in np.ndenumerate(arr):
            out[index] = self.reduce(sum((self.diff(p, q) * rate for q, rate in rates.items()),
                                         self.ring.zero))
        return out

    def coefficient_jacobian(self, vector: Array, variables: Sequence[str]) -> Array:
        """∂/∂ of plain (non-coordinate) variables, e.g. a linear form's coefficients."""
        vector = np.asarray(vector, dtype=object).reshape(-1)
        out = self.zeros(len(vector), len(variables))
        for i, p in enumerate(vector):
            for j, v in enumerate(variables):
                out[i, j] = p.diff(self._gen[v])
        return out

    def substitute(self, arr: Array, values: Mapping[str, Poly]) -> Array:
        """Replace variables by ring elements (e.g. q̇ → H̄ ζ̇), then reduce."""
        pairs = [(self._gen[name], value) for name, value in values.items()]
        arr = np.asarray(arr, dtype=object)
        out = self.zeros(*arr.shape)
        for index, p in np.ndenumerate(arr):
            out[index] = self.reduce(p.compose(pairs) if pairs else p)
        return out

    # ---- back to ordinary sympy ----------------------------------------------------
    def to_sympy(self, p: Poly) -> sp.Expr:
        """The polynomial as a sympy expression in the coordinates (cos → sp.cos, …)."""
        symbols = {n: sp.Symbol(n, real=True) for n in self.names}
        replacement = {}
        for angle, g in self.angles.items():
            a = symbols[angle]
            replacement[symbols[g.cos]] = sp.cos(a)
            replacement[symbols[g.sin]] = sp.sin(a)
            replacement[symbols[g.csc]] = 1 / sp.sin(a)
        return p.as_expr().xreplace(replacement)


def determinant(A: Array, zero) -> Poly:
    """Laplace expansion along the first row (small matrices)."""
    n = A.shape[0]
    if n == 1:
        return A[0, 0]
    return sum(((-1) ** j * A[0, j] * determinant(np.delete(A[1:], j, axis=1), zero)
                for j in range(n) if A[0, j]), zero)


def adjugate(A: Array, zero) -> Array:
    """adj(A), so that A adj(A) = det(A) I."""
    n = A.shape[0]
    out = np.empty((n, n), dtype=object)
    for i in range(n):
        for j in range(n):
            minor = np.delete(np.delete(A, i, axis=0), j, axis=1)
            out[j, i] = (-1) ** (i + j) * determinant(minor, zero)
    return out


def matmul(a: Array, b: Array) -> Array:
    """Matrix product of ring-element arrays (numpy's object matmul)."""
    return np.asarray(a, dtype=object) @ np.asarray(b, dtype=object)


def block_diag(*blocks: Array, zero) -> Array:
    rows = sum(b.shape[0] for b in blocks)
    cols = sum(b.shape[1] for b in blocks)
    out = np.empty((rows, cols), dtype=object)
    out.fill(zero)
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out
