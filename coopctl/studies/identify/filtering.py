"""Zero-phase low-pass filtering and differentiation of a log (numpy only).

The filter is the magnitude response of a forward–backward (zero-phase) Butterworth filter of
order :data:`ORDER`, ``|H(f)|² = 1 / (1 + (f / f_c)^(2·ORDER))``, applied in the frequency
domain, and the derivative the same filter times ``2πi f``: no phase lag, no differentiation
noise above the cut-off. Before the transform each signal is extended at both ends by its
odd reflection (``2 x₀ − x_k``, as ``filtfilt`` pads) over :data:`EDGE_PERIODS` periods of the
cut-off, and the line through the extension's ends is taken out and added back, so that the
transform's periodic wrap joins nothing discontinuous. Samples within that span of either end
are dropped afterwards, where the extension still shows.

The cut-off (default :data:`DEFAULT_CUTOFF` Hz, ``--cutoff``) must lie above the motion's
bandwidth — an excitation of ``coopctl excite`` has none above its highest harmonic, 1 Hz by
default, where the filter passes 1 − 1e-8 of it — and below the sensors' noise. Every signal
of the reduced equations (q, ζ̇, ζ̈ and τ) passes the same filter, so that the equations hold
between the filtered signals as between the raw ones, up to the product terms of the
filtered noise. Torques a digital loop held from each sample to the next (a log's
``tau_held``) act, below the cut-off, as the samples delayed by half a step, and are filtered
so delayed. After filtering the samples are thinned to :data:`SAMPLES_PER_CUTOFF`
per cut-off period: neighbours closer than that carry no information the filter left.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopctl.model_format.errors import InputError
from coopctl.studies.identify.logs import RobotLog

ORDER = 4
DEFAULT_CUTOFF = 10.0
"""Hz."""
EDGE_PERIODS = 8.0
"""Periods of the cut-off (0.8 s at 10 Hz) reflected at each end, and dropped after filtering:
the reflection's kink in curvature has decayed below 1e-8 of the signal there."""
SAMPLES_PER_CUTOFF = 10
"""Samples kept per period of the cut-off (100 Hz at a 10 Hz cut-off: five times the rate the
filtered signals need)."""


def lowpass(x: np.ndarray, dt: float, cutoff: float,
            delay: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The zero-phase filtered signal and its time derivative (module docstring); ``x`` is
    samples × channels, sampled every ``dt`` seconds, and each channel is delayed by its
    ``delay`` [s] (default none) — the phase e^(−2πi f delay), exact for a band-limited signal."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    pad = min(n - 1, math.ceil(EDGE_PERIODS / (cutoff * dt)))
    extended = np.concatenate([2 * x[:1] - x[pad:0:-1], x, 2 * x[-1:] - x[-2:-pad - 2:-1]])
    m = extended.shape[0]
    slope = (extended[-1] - extended[0]) / ((m - 1) * dt)
    line = extended[0] + slope * (dt * np.arange(m))[:, None]
    f = np.fft.rfftfreq(m, dt)
    spectrum = np.fft.rfft(extended - line, axis=0) * (1.0 / (1.0 + (f / cutoff) ** (2 * ORDER)))[:, None]
    if delay is not None:
        spectrum = spectrum * np.exp(-2j * np.pi * np.outer(f, delay))
        line = line - slope * np.asarray(delay)
    smooth = np.fft.irfft(spectrum, m, axis=0) + line
    rate = np.fft.irfft(spectrum * (2j * np.pi * f)[:, None], m, axis=0) + slope
    return smooth[pad:pad + n], rate[pad:pad + n]


@dataclass(frozen=True)
class FilteredLog:
    """A log's samples after filtering, the edges dropped and thinned: q, ζ̇, ζ̈ = dζ̇/dt, τ
    and the gripper wrench (None without one)."""

    source: Path
    t: np.ndarray
    q: np.ndarray
    zeta_dot: np.ndarray
    zeta_ddot: np.ndarray
    tau: np.ndarray
    gripper_wrench: np.ndarray | None

    @property
    def samples(self) -> int:
        return self.t.size


def check_cutoff(cutoff: float, dt: float, source: Path, option: str = "--cutoff") -> None:
    """Refuse a cut-off at or above the log's Nyquist frequency."""
    if not 0 < cutoff < 0.5 / dt:
        raise InputError(source, None, f"the cut-off {cutoff:g} Hz ({option}) must lie below the Nyquist frequency "
                                       f"{0.5 / dt:g} Hz of this log (sampled every {dt:g} s)")


def filtered(log: RobotLog, cutoff: float = DEFAULT_CUTOFF) -> FilteredLog:
    """``log`` filtered and differentiated (module docstring)."""
    dt = log.dt
    check_cutoff(cutoff, dt, log.source)
    edge = math.ceil(EDGE_PERIODS / (cutoff * dt))
    step = max(1, int(1.0 / (SAMPLES_PER_CUTOFF * cutoff * dt)))
    if log.t.size <= 2 * edge + 1:
        raise InputError(log.source, "t", f"{log.t.size} samples ({log.t[-1] - log.t[0]:g} s): no longer than "
                                          f"the filter's edges, {EDGE_PERIODS:g}/{cutoff:g} Hz = "
                                          f"{EDGE_PERIODS / cutoff:g} s at each end")
    parts = [log.q, log.zeta_dot, log.tau] + ([] if log.gripper_wrench is None else [log.gripper_wrench])
    widths = np.cumsum([0] + [p.shape[1] for p in parts])
    delay = np.zeros(widths[-1])
    if log.tau_held:
        delay[widths[2]:widths[3]] = dt / 2
    smooth, rate = lowpass(np.hstack(parts), dt, cutoff, delay)
    keep = slice(edge, log.t.size - edge, step)
    block = [smooth[keep, a:b] for a, b in zip(widths[:-1], widths[1:])]
    zeta_ddot = rate[keep, widths[1]:widths[2]]
    return FilteredLog(log.source, log.t[keep], block[0], block[1], zeta_ddot, block[2],
                       block[3] if log.gripper_wrench is not None else None)
