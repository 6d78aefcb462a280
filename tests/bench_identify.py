"""Identification (issue 20), part of ``make bench`` (or ``python tests/bench_identify.py``):
60 s of 1 kHz logs of TIAGo (an optimised excitation driven on the one-robot model plant, its
inertials ±30 %), identified by least squares alone and with the physically consistent fit
(the LMI), from the logs in memory (filtering, the stacked regressor, OLS and WLS, the LMI,
the held-out residual: everything ``coopctl identify`` computes but its files); the median and
min of repeated runs, and the time the drive took.

Not a test: nothing here asserts.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from coopctl.model.robot import load_robot  # noqa: E402
from coopctl.studies.identify import consistent  # noqa: E402
from coopctl.studies.identify.drive import drive, true_parameters  # noqa: E402
from coopctl.studies.identify.excitation import optimise  # noqa: E402
from coopctl.studies.identify.identification import identify  # noqa: E402

TARGETS_S = {"least_squares": 10.0, "with_lmi": 60.0}
REPEATS = 3


def _stats(values) -> dict:
    values = np.asarray(values, dtype=float)
    return {"median": float(np.median(values)), "min": float(values.min()), "n": int(values.size)}


def bench_identify(duration: float = 60.0) -> dict:
    rob = load_robot("tiago")
    truth = true_parameters(rob, 0.3, 1)
    started = time.perf_counter()
    exc, quality = optimise(rob, iterations=100, seed=0, duration=duration)
    excite_s = time.perf_counter() - started
    started = time.perf_counter()
    log = drive(rob, exc, "model", truth)
    drive_s = time.perf_counter() - started
    out = {"samples": int(log.t.size), "duration_s": duration, "excite_s": excite_s, "drive_s": drive_s,
           "condition_number": quality.condition_number}
    for key, lmi in (("least_squares", False), ("with_lmi", True)):
        if lmi and not consistent.available():
            out[key] = None
            continue
        times, stages = [], None
        for _ in range(REPEATS):
            started = time.perf_counter()
            result = identify(rob, [log], consistent=lmi)
            times.append(time.perf_counter() - started)
            stages = result.seconds
        out[key] = {"wall_s": _stats(times), "stages_s": stages,
                    "heldout_to_nominal_max": float((result.heldout_rms / result.nominal_rms).max())}
    return out


def print_identify(r: dict) -> None:
    print(f"\n== 13. identification: {r['duration_s']:g} s of 1 kHz TIAGo logs ({r['samples']} samples, model plant, "
          f"inertials ±30 %), median / min of {REPEATS} ==")
    print(f"  (excitation optimised in {r['excite_s']:.1f} s, condition number {r['condition_number']:.3g}; "
          f"driven in {r['drive_s']:.1f} s)")
    for key, label in (("least_squares", "least squares"), ("with_lmi", "with the LMI")):
        s = r[key]
        if s is None:
            print(f"  {label:<15} not measured: cvxpy is not installed (pip install 'coopctl[identify]')")
            continue
        w, target = s["wall_s"], TARGETS_S[key]
        stages = ", ".join(f"{k} {v:.2f}" for k, v in s["stages_s"].items() if k != "total")
        print(f"  {label:<15} {w['median']:6.2f} / {w['min']:6.2f} s   [{'ok ' if w['median'] <= target else 'MISS'}] "
              f"target ≤ {target:g} s   ({stages} s; held-out / nominal torque RMS ≤ "
              f"{s['heldout_to_nominal_max']:.2g})")


if __name__ == "__main__":
    print_identify(bench_identify())
