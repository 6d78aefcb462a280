"""Ordinary and weighted least squares of the stacked equations Y_s π_b = u (Gautier's method).

The regressor's columns are scaled to unit norm before the QR factorisation, so that the
condition number (reported of the scaled columns, the units of the parameters factored out,
and of the raw ones) measures the excitation, not the units. Weighted least squares weights
each equation row (one per quasi-velocity) by 1/σ_i, σ_i the RMS of its ordinary
least-squares residual with the degrees of freedom counted; the covariance of the estimate
is s² (Y_wᵀ Y_w)⁻¹ with s² the weighted residual's variance if the rows were independent. They
are not: filtered samples are correlated over a cut-off period, and a plant's departures from
the model (a soft contact's tilt, an integrator's damping) leave residuals correlated over the
motion itself. So each deviation is the larger of that and the block sandwich (batch means)
(Y_wᵀY_w)⁻¹ (Σ_b g_b g_bᵀ) (Y_wᵀY_w)⁻¹, g_b = Σ_{rows of block b} y_r e_r over consecutive
blocks of :data:`BLOCK_SAMPLES` samples of each log, which counts a block's correlated
residuals once. A base parameter's relative standard deviation is its deviation over
|estimate|; it ranks the parameters, it is no calibrated probability of a bias.

A direction of the base parameters the logs do not excite (a singular value below
:data:`RANK_TOLERANCE` of the largest, columns scaled) is refused, naming the parameters it
combines.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopctl.model_format.errors import InputError
from coopctl.studies.identify.regression import Equations

BLOCK_SAMPLES = 100
"""Filtered samples per block of the sandwich covariance (1 s at the default cut-off)."""
RANK_TOLERANCE = 1e-8
"""Singular values of the column-scaled stacked regressor below this fraction of the largest
are directions the logs do not excite (the base parameters' own method uses the same, MODEL §4)."""


@dataclass(frozen=True)
class Fit:
    """A least-squares estimate of the base parameters with its statistics: per base
    parameter the estimate, standard deviation and relative standard deviation; the
    condition numbers of the (weighted) stacked regressor, columns scaled to unit norm and
    raw; per equation row the residual's RMS and the σ it was weighted by (1 for ordinary
    least squares); ``information_root`` R with Y_wᵀY_w / s² = RᵀR (the data's information
    about the base parameters, what the consistent fit weighs its misfit by)."""

    method: str
    estimate: np.ndarray
    std: np.ndarray
    relative_std: np.ndarray
    condition_number: float
    condition_number_raw: float
    residual_rms: np.ndarray
    row_sigma: np.ndarray
    information_root: np.ndarray


def _directions(vectors: np.ndarray, names: Sequence[str]) -> str:
    """Each direction by its three largest components."""
    texts = []
    for v in vectors.T:
        top = np.argsort(-np.abs(v))[:3]
        texts.append(" + ".join(f"{v[k]:+.2f} {names[k]}" for k in top if abs(v[k]) > 1e-3))
    return "; ".join(f"[{t}]" for t in texts[:5]) + (f"; and {len(texts) - 5} more" if len(texts) > 5 else "")


def _solve(A: np.ndarray, u: np.ndarray, names: Sequence[str], sources: str):
    """Least squares of A x = u through scaled columns: (x, residual, R of the scaled
    columns, column scales, singular values)."""
    scale = np.linalg.norm(A, axis=0)
    silent = np.flatnonzero(scale <= RANK_TOLERANCE * scale.max(initial=0.0))
    if silent.size:
        raise InputError(sources, None, f"the logs do not excite {silent.size} base parameter(s) at all: "
                                        f"{', '.join(names[k] for k in silent[:8])}"
                                        f"{', …' if silent.size > 8 else ''}; log a richer motion (`coopctl excite`)")
    # the triangular factor of [A | u] alone (Q is never formed): R and Qᵀu
    augmented = np.linalg.qr(np.column_stack([A / scale, u]), mode="r")
    R, projected = augmented[:-1, :-1], augmented[:-1, -1]
    _, sigma, Vt = np.linalg.svd(R)
    weak = sigma < RANK_TOLERANCE * sigma[0]
    if weak.any():
        raise InputError(sources, None, f"the logs do not excite {int(weak.sum())} direction(s) of the base "
                                        f"parameters (rank {int((~weak).sum())} of {len(names)}): "
                                        f"{_directions(Vt[weak].T, names)}; log a richer motion "
                                        "(`coopctl excite`)")
    z = np.linalg.solve(R, projected)
    x = z / scale
    return x, u - A @ x, R, scale, sigma


def fit(eq: Equations, names: Sequence[str], sources: str, weighted: bool = True) -> Fit:
    """The ordinary (``weighted`` False) or weighted least-squares estimate (module docstring);
    ``sources`` names the logs in a refusal."""
    rows, nz = eq.samples * eq.u.shape[1], eq.u.shape[1]
    nb = eq.Y.shape[2]
    if rows <= nb:
        raise InputError(sources, None, f"{eq.samples} filtered samples give {rows} equations for {nb} base "
                                        "parameters: the logs are too short")
    Y, u = eq.Y.reshape(rows, nb), eq.u.reshape(rows)
    sigma_rows = np.ones(nz)
    x, residual, R, scale, sigma = _solve(Y, u, names, sources)
    w = np.ones(rows)
    if weighted:
        per_row = np.sqrt((residual.reshape(eq.samples, nz) ** 2).sum(axis=0) / (eq.samples - nb / nz))
        floor = 1e-9 * per_row.max(initial=0.0)
        sigma_rows = np.maximum(per_row, floor) if floor > 0 else np.ones(nz)
        w = np.tile(1.0 / sigma_rows, eq.samples)
        x, weighted_residual, R, scale, sigma = _solve(Y * w[:, None], u * w, names, sources)
        residual = weighted_residual / w
    e = residual * w
    s2 = float(e @ e) / (rows - nb)
    R_inv = np.linalg.inv(R)
    unscaled = R_inv @ R_inv.T
    independent = s2 * np.diag(unscaled)
    # the sandwich over blocks: S = Σ_b g_b g_bᵀ, g_b the block's sum of (scaled, weighted) rows × residuals
    scores = ((Y * w[:, None] / scale) * e[:, None]).reshape(eq.samples, nz, nb).sum(axis=1)
    blocks = np.concatenate([np.arange(count) // BLOCK_SAMPLES + 1e6 * k for k, count in enumerate(eq.counts)])
    _, block = np.unique(blocks, return_inverse=True)
    sums = np.zeros((block.max() + 1, nb))
    np.add.at(sums, block, scores)
    correlated = np.einsum("ij,bj->bi", unscaled, sums)
    sandwich = (correlated ** 2).sum(axis=0) * rows / (rows - nb)
    std = np.sqrt(np.maximum(independent, sandwich)) / scale
    with np.errstate(divide="ignore"):
        relative = np.where(x != 0, std / np.abs(x), np.inf)
    information = (R * scale) / np.sqrt(s2) if s2 > 0 else R * scale
    raw = np.linalg.svd(R * scale, compute_uv=False)
    return Fit(method="wls" if weighted else "ols", estimate=x, std=std, relative_std=relative,
               condition_number=float(sigma[0] / sigma[-1]), condition_number_raw=float(raw[0] / raw[-1]),
               residual_rms=np.sqrt((residual.reshape(eq.samples, nz) ** 2).mean(axis=0)),
               row_sigma=sigma_rows, information_root=information)
