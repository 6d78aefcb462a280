"""Trig polynomials → CasADi SX (one converter, memoised).

A polynomial becomes a sum of monomials; each monomial is built as a product along a trie
of exponent prefixes, so products that several entries share (cos θ1 · sin θ2, …) are
built once. Cosines and sines of each angle are computed once. CasADi's own ``cse``
option then removes what remains in common.
"""
from __future__ import annotations

from collections.abc import Collection, Mapping

import casadi as ca
import numpy as np

from modelgen.trig_polynomials import Array, Poly, TrigPolynomialRing


class CasadiConverter:
    """Converts ring elements of ``ring`` given SX scalars for its coordinates and variables."""

    def __init__(self, ring: TrigPolynomialRing, symbols: Mapping[str, ca.SX],
                 parameters: Collection[str] = ()):
        self.ring = ring
        self._is_parameter = [name in parameters for name in ring.names]
        self._combinations: dict[tuple, ca.SX] = {}
        base: dict[str, ca.SX] = dict(symbols)
        for angle, g in ring.angles.items():
            base[g.cos] = ca.cos(symbols[angle])
            base[g.sin] = ca.sin(symbols[angle])
            base[g.csc] = 1 / base[g.sin]
        self._base = base
        self._prefix: dict[tuple[int, ...], ca.SX] = {}
        self._powers: dict[tuple[int, int], ca.SX] = {}

    def _power(self, index: int, exponent: int) -> ca.SX:
        key = (index, exponent)
        if key not in self._powers:
            x = self._base[self.ring.names[index]]
            self._powers[key] = x if exponent == 1 else (
                x * x if exponent == 2 else self._power(index, exponent - 1) * x)
        return self._powers[key]

    def monomial(self, exponents: tuple[int, ...]) -> ca.SX | None:
        """Π gen^e, built along the trie of exponent prefixes; None for the constant 1."""
        factors = [(i, e) for i, e in enumerate(exponents) if e]
        if not factors:
            return None
        key: tuple[int, ...] = ()
        value = None
        for i, e in factors:
            key = key + (i, e)
            if key not in self._prefix:
                power = self._power(i, e)
                self._prefix[key] = power if value is None else value * power
            value = self._prefix[key]
        return value

    def _sum(self, terms) -> ca.SX:
        """Σ c · m over (coefficient, SX-or-None) pairs, skipping products by ±1."""
        total = None
        for c, mono in terms:
            if mono is None:
                term = ca.SX(c)
            elif c == 1.0:
                term = mono
            elif c == -1.0:
                term = -mono
            else:
                term = c * mono
            total = term if total is None else total + term
        return ca.SX(0) if total is None else total

    def _combination(self, terms: tuple) -> ca.SX:
        """A polynomial in the parameters alone (mostly a linear combination such as
        I_xx − I_zz), built once however many entries use it."""
        if terms not in self._combinations:
            self._combinations[terms] = self._sum((float(c), self.monomial(e)) for e, c in terms)
        return self._combinations[terms]

    def convert(self, p: Poly) -> ca.SX:
        """Σ_m m(state) · L_m(parameters): group the terms by their non-parameter part."""
        groups: dict[tuple[int, ...], list] = {}
        for exponents, coeff in p.iterterms():
            state = tuple(0 if par else e for e, par in zip(exponents, self._is_parameter))
            rest = tuple(e if par else 0 for e, par in zip(exponents, self._is_parameter))
            groups.setdefault(state, []).append((rest, coeff))
        terms = []
        for state in sorted(groups):
            combination = tuple(sorted(groups[state]))
            if len(combination) == 1 and not any(combination[0][0]):
                terms.append((float(combination[0][1]), self.monomial(state)))
                continue
            if len(combination) == 1:
                rest, c = combination[0]
                combination, scale = ((rest, 1),), float(c)
            else:
                scale = 1.0
            inner = self._combination(combination)
            mono = self.monomial(state)
            terms.append((scale, inner if mono is None else mono * inner))
        return self._sum(terms)

    def convert_array(self, arr: Array) -> ca.SX:
        arr = np.asarray(arr, dtype=object)
        if arr.ndim == 1:
            arr = arr.reshape(-1, 1)
        out = ca.SX(*arr.shape)
        for (i, j), p in np.ndenumerate(arr):
            if p:
                out[i, j] = self.convert(p)
        return out
