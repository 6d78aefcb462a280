"""Statistics of a sweep's metrics over any number of runs in bounded memory, equal to numpy's.

The values come in chunks from a source read again for each pass (``Chunks``: the scratch file
of :mod:`coopctl.studies.run_records`, or arrays in memory); NaN marks a run that left a metric
undefined and is not counted. At most ``LOADED`` finite values are gathered and handed to numpy
(:func:`metric_statistics`). More are never held: the values of the ranks that the median and
the 95th percentile need are found by radix selection — four passes over the chunks, each
counting the candidates by 16 bits of a key that orders float64 as the numbers are ordered —
and the median and the percentile are made from them as ``numpy.median`` and
``numpy.percentile`` (its default, linear) make them from the sorted values, so that a
summary is the same to the last bit whatever the number of runs.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np

Chunks = Callable[[], Iterable[np.ndarray]]
"""A fresh pass over some runs' values of one metric, in chunks of float64."""

LOADED = 1 << 18
"""Finite values gathered in memory (2 MiB) and given to numpy; larger sets are selected from."""
BINS = 24
"""Bins of a sweep's histograms."""
_SIGN = np.uint64(1 << 63)
_DIGIT = 16


def metric_statistics(values: np.ndarray) -> dict[str, float] | None:
    """min / median / p95 / max of the finite values; None when there are none."""
    v = values[np.isfinite(values)]
    if not v.size:
        return None
    return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max()),
            "p95": float(np.percentile(v, 95))}


def _finite(chunk: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(chunk[np.isfinite(chunk)], dtype=np.float64)


def _keys(values: np.ndarray) -> np.ndarray:
    """Unsigned keys ordered as the (finite) values: the sign bit flipped for positive values,
    every bit for negative ones."""
    bits = values.view(np.uint64)
    return np.where(bits & _SIGN, ~bits, bits | _SIGN)


def _value(key: int) -> float:
    bits = key & ~(1 << 63) if key >> 63 else ~key & ((1 << 64) - 1)
    return float(np.array([bits], dtype=np.uint64).view(np.float64)[0])


def order_statistics(chunks: Chunks, ranks: Iterable[int]) -> dict[int, float]:
    """The finite value of each rank (0: the smallest) among the chunks' finite values, by
    radix selection on :func:`_keys`: four passes, memory independent of the values' number."""
    known = {rank: 0 for rank in set(ranks)}               # the key's digits found so far
    below = dict(known)                                    # candidates ranked below each rank
    for digits in range(64 // _DIGIT):
        shift = 64 - _DIGIT * (digits + 1)
        counts = {rank: np.zeros(1 << _DIGIT, dtype=np.int64) for rank in known}
        for chunk in chunks():
            keys = _keys(_finite(chunk))
            digit = (keys >> np.uint64(shift)) & np.uint64((1 << _DIGIT) - 1)
            for rank, prefix in known.items():
                candidates = digit if not digits else digit[(keys >> np.uint64(shift + _DIGIT)) == np.uint64(prefix)]
                counts[rank] += np.bincount(candidates.astype(np.int64), minlength=1 << _DIGIT)
        for rank, count in counts.items():
            cumulative = np.cumsum(count)
            d = int(np.searchsorted(cumulative, rank - below[rank], side="right"))
            below[rank] += int(cumulative[d - 1]) if d else 0
            known[rank] = (known[rank] << _DIGIT) | d
    return {rank: _value(key) for rank, key in known.items()}


def _lerp(a: float, b: float, t: float) -> float:
    """numpy's linear interpolation of a quantile between neighbours a ≤ b (``_lerp``: from
    the upper neighbour when t ≥ ½)."""
    diff = b - a
    return b - diff * (1 - t) if t >= 0.5 else a + diff * t


def statistics(chunks: Chunks, loaded: int = LOADED) -> dict[str, float] | None:
    """:func:`metric_statistics` of the finite values of ``chunks``, the same numbers, in
    memory independent of how many there are (see the module docstring)."""
    count, low, high, kept = 0, math.inf, -math.inf, []
    for chunk in chunks():
        finite = _finite(chunk)
        if finite.size:
            count += finite.size
            low, high = min(low, float(finite.min())), max(high, float(finite.max()))
            if count <= loaded:
                kept.append(finite)
    if count <= loaded:
        return metric_statistics(np.concatenate(kept)) if kept else None
    n = count
    middle = [n // 2 - 1, n // 2] if n % 2 == 0 else [(n - 1) // 2]
    virtual = (n - 1) * 0.95                               # numpy's q = 95 / 100, index (n − 1) q
    previous = min(math.floor(virtual), n - 1)
    following = min(previous + 1, n - 1)
    values = order_statistics(chunks, [*middle, previous, following])
    median = (values[middle[0]] + values[middle[-1]]) / 2 if len(middle) == 2 else values[middle[0]]
    p95 = values[n - 1] if virtual >= n - 1 else _lerp(values[previous], values[following], virtual - previous)
    return {"min": low, "median": median, "max": high, "p95": p95}


Histogram = tuple[np.ndarray, np.ndarray]
"""Counts of :data:`BINS` bins and their edges."""
Rows = Callable[[], Iterable[dict[str, np.ndarray]]]
"""A fresh pass over some runs' values of several metrics: chunks of each, by name."""


def histograms(rows: Rows, keys: Iterable[str]) -> dict[str, Histogram | None]:
    """Per key, the counts of its finite values in :data:`BINS` equal bins from the least to
    the greatest (the bins of ``numpy.histogram`` and of matplotlib's ``hist``) and the bins'
    edges, in two passes; None for a key with no finite value."""
    keys = tuple(keys)
    low, high = dict.fromkeys(keys, math.inf), dict.fromkeys(keys, -math.inf)
    for chunk in rows():
        for key in keys:
            finite = _finite(chunk[key])
            if finite.size:
                low[key], high[key] = min(low[key], float(finite.min())), max(high[key], float(finite.max()))
    counts = {key: np.zeros(BINS, dtype=np.int64) for key in keys if low[key] <= high[key]}
    for chunk in rows():
        for key in counts:
            counts[key] += np.histogram(_finite(chunk[key]), bins=BINS, range=(low[key], high[key]))[0]
    return {key: (counts[key], np.histogram_bin_edges(np.empty(0), bins=BINS, range=(low[key], high[key])))
            if key in counts else None for key in keys}


def array_histograms(values: dict[str, np.ndarray]) -> dict[str, Histogram | None]:
    """:func:`histograms` of arrays in memory."""
    return histograms(lambda: [values], values)
