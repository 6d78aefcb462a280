"""``make bench``, the whole command: warm ``coopctl run paper`` (the structure compiled,
figures included) against the time to start Python and import numpy and casadi, each the
median of repeats, alternated so that a load on the machine hits both alike. Nothing is
asserted.
"""
from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_RATIO = 6.0
"""The warm command may cost at most this many Python starts with numpy and casadi."""


def _wall(command: list[str], cwd: Path) -> float:
    start = time.perf_counter()
    subprocess.run(command, cwd=cwd, check=True, capture_output=True)
    return time.perf_counter() - start


def bench_command(repeats: int = 11) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run = [sys.executable, "-m", "coopctl", "run", "paper", "--out", str(tmp / "paper")]
        start = [sys.executable, "-c", "import numpy, casadi"]
        _wall(run, tmp)                                  # compile (or load) and warm the caches
        runs, starts = [], []
        for _ in range(repeats):
            starts.append(_wall(start, tmp))
            runs.append(_wall(run, tmp))
    return {"python_numpy_casadi_s": float(np.median(starts)), "run_paper_s": float(np.median(runs)),
            "run_paper_min_s": float(np.min(runs)),
            "ratio": float(np.median(runs) / np.median(starts)), "target_ratio": TARGET_RATIO}


def print_command(r: dict) -> None:
    ok = "ok " if r["ratio"] <= TARGET_RATIO else "MISS"
    print("\n== the whole command: warm `coopctl run paper`, figures included ==")
    print(f"  python + numpy + casadi {r['python_numpy_casadi_s']:.3f} s, coopctl run paper "
          f"{r['run_paper_s']:.3f} s (min {r['run_paper_min_s']:.3f}): {r['ratio']:.1f}×   "
          f"[{ok}] target ≤ {TARGET_RATIO:g}×")
