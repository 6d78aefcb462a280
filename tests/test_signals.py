"""Signals: SIGTERM and SIGHUP stop a command as Ctrl-C does (partial results, exit 128 +
the signal), Ctrl-C to the whole process group during a compilation exits 130 and leaves the
cache as it was, and no child process — the compiler and its own programs, a Dask cluster's
workers — outlives the command, however it ends (SIGKILL included)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import PROJECT


def _processes() -> dict[int, tuple[str, str, int]]:
    """pid → (name, state, parent pid) of every process (Linux /proc)."""
    found = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", encoding="utf-8", errors="replace") as stat:
                    text = stat.read()
            except OSError:
                continue
            rest = text.rsplit(")", 1)[1].split()
            found[int(entry)] = (text.split("(", 1)[1].rsplit(")", 1)[0], rest[0], int(rest[1]))
    return found


def _descendants(pid: int) -> list[tuple[int, str]]:
    processes, found, frontier = _processes(), [], [pid]
    while frontier:
        parent = frontier.pop()
        for child, (name, _, ppid) in processes.items():
            if ppid == parent:
                found.append((child, name))
                frontier.append(child)
    return found


def _running(pids) -> list[int]:
    """Those of ``pids`` still running (a zombie has ended: only its exit status is left)."""
    processes = _processes()
    return [pid for pid in pids if pid in processes and processes[pid][1] != "Z"]


def _start(args: list[str], env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "coopctl", *args], cwd=PROJECT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True, env={**os.environ, **(env or {})})


def _wait_for(process: subprocess.Popen, found, timeout: float = 90) -> list[tuple[int, str]]:
    """The process's descendants once ``found(descendants)`` holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        tree = _descendants(process.pid)
        if found(tree):
            return tree
        time.sleep(0.02)
    process.kill()
    raise AssertionError(f"not seen within {timeout} s: {tree}")


def _ended(pids, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while _running(pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not _running(pids)


@pytest.mark.parametrize("signum", [signal.SIGTERM, pytest.param(signal.SIGHUP, marks=pytest.mark.slow)],
                         ids=["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_keep_the_partial_run(tmp_path, signum):
    out = tmp_path / "long"
    process = _start(["run", "paper", "--duration", "3000", "--window", "0", "3000", "--record-every", "100",
                      "--out", str(out)], env={"TQDM_DELAY": "0"})
    seen = b""
    while b"simulated" not in seen:                     # the rollout is under way
        seen += os.read(process.stderr.fileno(), 4096)
    time.sleep(0.5)
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signum and b"Traceback" not in stderr, stderr.decode()
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["interrupted"] is True and summary["completed"] is False
    with np.load(out / "trajectory.npz") as npz:
        assert npz["t"][-1] > 0.0


@pytest.mark.parametrize("how", ["ctrl-c to the group", pytest.param("SIGTERM to the process", marks=pytest.mark.slow),
                                 pytest.param("SIGKILL to the process", marks=pytest.mark.slow)])
def test_a_compilation_interrupted_ends_with_its_compiler_and_leaves_the_cache_intact(tmp_path, how):
    """The first run with an empty cache compiles the paper robot's kernels: stopped while
    gcc's cc1 runs, the command ends with 130 (143; SIGKILL: 137), gcc and cc1 end with it,
    and the cache holds nothing half-built — the next run builds and runs from it."""
    env = {"COOPCTL_CACHE": str(tmp_path / "cache")}
    args = ["run", "paper", "--duration", "0.2", "--window", "0", "0.2", "--no-figures"]
    process = _start([*args, "--out", str(tmp_path / "a")], env=env)
    tree = _wait_for(process, lambda tree: any(name == "cc1" for _, name in tree))
    if how == "ctrl-c to the group":
        os.killpg(process.pid, signal.SIGINT)            # what a terminal does
    else:
        process.send_signal(signal.SIGTERM if how.startswith("SIGTERM") else signal.SIGKILL)
    _, stderr = process.communicate(timeout=60)
    expected = {"ctrl-c to the group": 130, "SIGTERM to the process": 143, "SIGKILL to the process": -9}[how]
    assert process.returncode == expected and b"Traceback" not in stderr, stderr.decode()
    assert _ended([pid for pid, _ in tree]), _running([pid for pid, _ in tree])
    built = [p for p in (tmp_path / "cache").rglob("*") if p.is_file()]
    assert not any(p.suffix == ".so" for p in built), built
    again = _start([*args, "--out", str(tmp_path / "b")], env=env)
    _, stderr = again.communicate(timeout=300)
    assert again.returncode == 0, stderr.decode()
    left = [p.name for p in (tmp_path / "cache").rglob(".*") if p.is_file()]
    assert left == [], left                              # a killed build's partial library removed
    assert not (tmp_path / "a").exists() and (tmp_path / "b" / "summary.json").exists()


@pytest.mark.parametrize("signum", [pytest.param(signal.SIGTERM, marks=pytest.mark.slow), signal.SIGKILL],
                         ids=["SIGTERM", "SIGKILL"])
def test_a_dask_clusters_workers_end_with_the_sweep(tmp_path, signum):
    process = _start(["sweep", "paper", "--n", "64", "--dask", "local", "--workers", "2", "--no-figures",
                      "--out", str(tmp_path / "sweep")])
    tree = _wait_for(process, lambda tree: sum(name.startswith("python") for _, name in tree) >= 2, timeout=120)
    time.sleep(2.0)                                       # the workers run their first tasks
    tree = _descendants(process.pid)
    process.send_signal(signum)
    process.communicate(timeout=90)
    assert process.returncode == (128 + signum if signum != signal.SIGKILL else -signum)
    assert _ended([pid for pid, _ in tree], timeout=30), _running([pid for pid, _ in tree])
