"""Trig polynomials → CasADi SX (one converter, memoised).

A polynomial is evaluated in nested, factored form: its terms are grouped by their part in
the outer variables (coordinates, cosines, sines), each group's cofactor by its part in the
rate variables (velocities, accelerations), and what remains is a polynomial in the
parameters:

    p = Σ_a t_a(q) · Σ_b v_b(ζ̇, …) · L_ab(π)

Each monomial is built once along a trie of exponent prefixes, and each cofactor (a
linear combination such as I_xx − I_zz, or a velocity form) once however many entries
share it. On the paper robot's regressor this takes 400 instructions to 255 against a flat sum of
monomials; CasADi's own ``cse`` option then removes what remains in common.
"""
from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence

import casadi as ca
import numpy as np

from modelgen.trig_polynomials import Array, Poly, TrigPolynomialRing

Terms = tuple[tuple[tuple[int, ...], object], ...]


class CasadiConverter:
    """Converts ring elements of ``ring`` given SX scalars for its coordinates and variables.

    ``levels`` lists the inner variable classes, outermost first after the coordinates:
    typically (rates, parameters). Variables in no class are outer."""

    def __init__(self, ring: TrigPolynomialRing, symbols: Mapping[str, ca.SX],
                 levels: Sequence[Collection[str]] = ()):
        self.ring = ring
        base: dict[str, ca.SX] = dict(symbols)
        for angle, g in ring.angles.items():
            base[g.cos] = ca.cos(symbols[angle])
            base[g.sin] = ca.sin(symbols[angle])
            base[g.csc] = 1 / base[g.sin]
        self._base = base
        level_of = {name: depth + 1 for depth, names in enumerate(levels) for name in names}
        self._level = [level_of.get(name, 0) for name in ring.names]
        self._depth = len(levels) + 1
        self._prefix: dict[tuple[int, ...], ca.SX] = {}
        self._powers: dict[tuple[int, int], ca.SX] = {}
        self._cofactors: dict[tuple, ca.SX] = {}

    def _power(self, index: int, exponent: int) -> ca.SX:
        key = (index, exponent)
        if key not in self._powers:
            x = self._base[self.ring.names[index]]
            self._powers[key] = x if exponent == 1 else (
                x * x if exponent == 2 else self._power(index, exponent - 1) * x)
        return self._powers[key]

    def monomial(self, exponents: tuple[int, ...]) -> ca.SX | None:
        """Π gen^e, built along the trie of exponent prefixes; None for the constant 1."""
        key: tuple[int, ...] = ()
        value = None
        for i, e in enumerate(exponents):
            if not e:
                continue
            key = key + (i, e)
            if key not in self._prefix:
                power = self._power(i, e)
                self._prefix[key] = power if value is None else value * power
            value = self._prefix[key]
        return value

    @staticmethod
    def _scaled(c: float, x: ca.SX | None) -> ca.SX:
        if x is None:
            return ca.SX(c)
        return x if c == 1.0 else -x if c == -1.0 else c * x

    def _factored(self, terms: Terms, depth: int) -> ca.SX:
        """Σ over ``terms`` (exponents, coefficient), grouped from level ``depth`` inwards."""
        if depth == self._depth - 1 or len(terms) == 1:
            total = None
            for exponents, coeff in terms:
                term = self._scaled(float(coeff), self.monomial(exponents))
                total = term if total is None else total + term
            return ca.SX(0) if total is None else total
        groups: dict[tuple[int, ...], list] = {}
        for exponents, coeff in terms:
            outer = tuple(e if level == depth else 0 for e, level in zip(exponents, self._level))
            inner = tuple(0 if level == depth else e for e, level in zip(exponents, self._level))
            groups.setdefault(outer, []).append((inner, coeff))
        total = None
        for outer in sorted(groups):
            cofactor = self._cofactor(tuple(sorted(groups[outer])), depth + 1)
            mono = self.monomial(outer)
            term = cofactor if mono is None else mono * cofactor
            total = term if total is None else total + term
        return total

    def _cofactor(self, terms: Terms, depth: int) -> ca.SX:
        key = (depth, terms)
        if key not in self._cofactors:
            self._cofactors[key] = self._factored(terms, depth)
        return self._cofactors[key]

    def convert(self, p: Poly) -> ca.SX:
        return self._factored(tuple(sorted(p.iterterms())), 0)

    def convert_array(self, arr: Array) -> ca.SX:
        arr = np.asarray(arr, dtype=object)
        if arr.ndim == 1:
            arr = arr.reshape(-1, 1)
        out = ca.SX(*arr.shape)
        for (i, j), p in np.ndenumerate(arr):
            if p:
                out[i, j] = self.convert(p)
        return out
