"""``make bench``: the controller exported as C (``coopctl export-controller``), timed by its own
example (``example/main.c``, built by the package's Makefile: gcc -std=c99 -O2) on the 1 kHz
records of its measurements (the model-plant run, without the irregular tail's gaps), and its
instructions per step counted by callgrind (deterministic): the paper scenario and the
integral force law with its estimator (``paper_measured_forces``). Median of 5 runs of the
example, each the median of its passes over the file. Nothing is asserted.
"""
from __future__ import annotations

import re
import shutil
import statistics
import subprocess
import tempfile
from pathlib import Path

from coopctl.deploy.example_run import RECORDED_SECONDS
from coopctl.deploy.export import export_controller
from coopctl.scenario.scenario_file import load_scenario

TARGETS_NS = {"paper": 2000.0, "paper_measured_forces": 4000.0}
"""The step's time each scenario's exported controller may take."""
RUNS = 5


def regular_rows(measurements: Path, target: Path) -> int:
    """The measurements' recorded rows (t ≤ the recorded run's end) into ``target``; their count."""
    lines = measurements.read_text().splitlines(keepends=True)
    comments = [line for line in lines if line.startswith("#")]
    header, *rows = [line for line in lines if not line.startswith("#")]
    kept = [row for row in rows if float(row.split(",", 1)[0]) <= RECORDED_SECONDS + 1e-9]
    target.write_text("".join([*comments, header, *kept]))
    return len(kept)


def instructions_per_step(main: Path, measurements: Path, rows: int, folder: Path) -> float | None:
    """Instructions callgrind counts inside ``coopctl_step`` per call, over one pass of the
    measurements (None without valgrind)."""
    if shutil.which("valgrind") is None:
        return None
    out = folder / "callgrind.out"
    subprocess.run(["valgrind", "--tool=callgrind", "--toggle-collect=coopctl_step", f"--callgrind-out-file={out}",
                    str(main), str(measurements), str(folder / "outputs_callgrind.csv"), "0"],
                   check=True, capture_output=True)
    summary = re.search(r"^summary:\s+(\d+)", out.read_text(), re.MULTILINE)
    return int(summary.group(1)) / rows


def bench_deploy() -> dict:
    results = {}
    with tempfile.TemporaryDirectory(prefix="coopctl-bench-deploy-") as tmp:
        for name, target in TARGETS_NS.items():
            package = export_controller(load_scenario(name), Path(tmp) / name)
            subprocess.run(["make", "-s", "-C", str(package), "all"], check=True, capture_output=True)
            main = package / "build" / "double" / "main"
            measurements = package / "build" / "regular.csv"
            rows = regular_rows(package / "example" / "measurements.csv", measurements)
            times = []
            for _ in range(RUNS):
                printed = subprocess.run([str(main), str(measurements), str(package / "build" / "outputs.csv")],
                                         check=True, capture_output=True, text=True).stdout
                times.append(float(re.search(r"^ns per step: (\d+)", printed, re.MULTILINE).group(1)))
            results[name] = {"ns_per_step": {"median": statistics.median(times), "min": min(times)},
                             "target_ns": target, "rows": rows,
                             "instructions_per_step": instructions_per_step(main, measurements, rows, package / "build")}
    return results


def print_deploy(d: dict) -> None:
    print("\n== 11. the controller exported as C (coopctl export-controller; the example's ns per step "
          "on its 1 kHz records, median / min of 5 runs) ==")
    for name, r in d.items():
        ns = r["ns_per_step"]
        count = r["instructions_per_step"]
        counted = "valgrind missing" if count is None else f"{count:.0f} instructions per step (callgrind)"
        print(f"  {name:<22} {ns['median'] / 1e3:5.2f} / {ns['min'] / 1e3:5.2f} µs, {counted}   "
              f"[{'ok ' if ns['median'] <= r['target_ns'] else 'MISS'}] target ≤ {r['target_ns'] / 1e3:g} µs")
