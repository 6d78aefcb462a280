"""The memory check before a run holds: the peak it estimates covers what the whole process
tree holds at its peak within 1.25× (sampled from /proc every 5 ms), for 10⁶ records and 10⁵,
with figures and without (whose memory no longer grows with the run). Each is a whole long
run: all run in `make test-slow`."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import time

import pytest

from conftest import PROJECT

PAGE = os.sysconf("SC_PAGE_SIZE")


def tree_memory(pid: int) -> int:
    """Bytes resident in process ``pid`` and all its descendants now."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", encoding="utf-8", errors="replace") as stat:
                    parents[int(entry)] = int(stat.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    tree, frontier = [pid], [pid]
    while frontier:
        parent = frontier.pop()
        children = [child for child, ppid in parents.items() if ppid == parent]
        tree += children
        frontier += children
    total = 0
    for member in tree:
        try:
            with open(f"/proc/{member}/statm", encoding="ascii") as statm:
                total += int(statm.read().split()[1]) * PAGE
        except (OSError, ValueError, IndexError):
            pass
    return total


def tree_peak(args: list[str]) -> tuple[int, str]:
    """The peak of the process tree of command ``args`` (sampled every 5 ms) and its stderr;
    the command must succeed."""
    process = subprocess.Popen(args, cwd=PROJECT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = 0
    while process.poll() is None:
        peak = max(peak, tree_memory(process.pid))
        time.sleep(0.005)
    err = process.stderr.read().decode()
    assert process.returncode == 0, err
    return peak, err


def peak_and_estimate(tmp_path, duration: float, figures: bool) -> tuple[float, float]:
    """The process tree's peak and the check's estimate of a run of ``duration`` seconds, its
    closed loop compiled beforehand (a compilation ends before the records are allocated, and
    has a check of its own: tests/test_compile_memory.py)."""
    warm = subprocess.run([sys.executable, "-m", "coopctl", "run", "paper", "--duration", "0.01", "--window", "0",
                           "0.01", "--no-figures", "--out", str(tmp_path / "warm")], cwd=PROJECT, capture_output=True)
    assert warm.returncode == 0, warm.stderr
    peak, err = tree_peak([sys.executable, "-m", "coopctl", "-v", "run", "paper", "--duration", str(duration),
                           "--window", "0", str(duration), "--out", str(tmp_path / "run"),
                           *([] if figures else ["--no-figures"])])
    estimate = float(re.search(r"memory: the run .* \(peak ([0-9.e+]+) MiB\)", err).group(1)) * 2**20
    return peak, estimate


@pytest.mark.slow
@pytest.mark.parametrize("figures", [False, True], ids=["no figures", "figures"])
@pytest.mark.parametrize("duration, low", [(100.0, 0.7), (1000.0, 0.8)], ids=["10^5 records", "10^6 records"])
def test_the_estimate_covers_the_peak(tmp_path, duration, low, figures):
    """Within 1.25× above, and not far below (where what the process holds before the run
    weighs more, for fewer records, the bound below is lower)."""
    peak, estimate = peak_and_estimate(tmp_path, duration, figures)
    print(f"{duration * 1000:.0f} records, figures {figures}: peak {peak / 2**20:.0f} MiB, "
          f"estimate {estimate / 2**20:.0f} MiB, ratio {peak / estimate:.3f}")
    assert low < peak / estimate <= 1.25, (peak / 2**20, estimate / 2**20)
