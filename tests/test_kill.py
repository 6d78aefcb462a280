"""Nothing lost at any instant: a results folder killed (SIGKILL) while it is replaced is at
every instant either the previous results or the new ones, whole; the next command recovers
or removes what the killed one left, says so in one line, and touches nothing it cannot
prove is a dead coopctl process's.

The kill loops kill at random instants (a fixed generator: repeatable); the long one, at 60
instants of a whole `coopctl run`, is marked slow (`make test-slow`)."""
from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import PROJECT, run_cli
from coopctl.model_format import staging
from coopctl.report.output_folder import MARKER, OutputFolder

QUICK = ["--window", "0", "0.2"]


def results_state(folder: Path) -> int:
    """The steps of the whole results folder at ``folder`` — every file its marker records is
    there, nothing else, the summary and the trajectory read back — or an assertion."""
    marker = json.loads((folder / MARKER).read_text())
    present = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    assert present == sorted([MARKER, *marker["files"]]), present
    summary = json.loads((folder / "summary.json").read_text())
    with np.load(folder / "trajectory.npz") as npz:
        assert npz["t"].size == summary["records"] == summary["steps"] + 1
    return summary["steps"]


def leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".coopctl-" in p.name and p.name != MARKER)


def _start(args: list[str], env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "coopctl", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=PROJECT, env={**os.environ, **(env or {})})


def kill_loop(tmp_path: Path, instants: int, seed: int, figures: bool = True) -> list[str]:
    """Run ``coopctl run`` into one folder again and again, each killed at a random instant of
    its whole run (set-up, rollout, figures, the exchange): after each kill the folder holds
    the previous results or the new ones. Returns what the commands said they recovered."""
    out = tmp_path / "run"
    durations = {200: "0.2", 300: "0.3"}
    options = [*QUICK, *([] if figures else ["--no-figures"])]
    started = time.monotonic()
    first = _start(["run", "paper", "--duration", "0.2", *options, "--out", str(out)])
    assert first.wait(timeout=120) == 0, first.stderr.read()
    whole = time.monotonic() - started                       # a whole command, to kill inside
    rng = np.random.default_rng(seed)
    said = []
    for _ in range(instants):
        before = results_state(out)
        steps = 500 - before                                # the other of 200 and 300
        process = _start(["run", "paper", "--duration", durations[steps], *options, "--out", str(out)])
        time.sleep(rng.uniform(0.0, 1.1 * whole))
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=60)
        said += [line for line in process.stderr.read().decode().splitlines() if "recovered" in line]
        assert results_state(out) in (before, steps)
    final = _start(["run", "paper", "--duration", "0.2", *options, "--out", str(out)])
    assert final.wait(timeout=120) == 0
    said += [line for line in final.stderr.read().decode().splitlines() if "recovered" in line]
    assert results_state(out) == 200 and leftovers(tmp_path) == [] and leftovers(out) == []
    return said


def test_a_run_killed_at_random_instants_leaves_old_or_new_results(tmp_path):
    said = kill_loop(tmp_path, 5, seed=1, figures=False)        # the slow loop below draws them
    assert all(line.startswith("coopctl: recovered an interrupted write of") and "is gone" in line
               for line in said)


@pytest.mark.slow
def test_a_run_killed_at_60_random_instants_leaves_old_or_new_results(tmp_path):
    said = kill_loop(tmp_path, 60, seed=2)
    assert said                                   # some kills landed while the results were written


REPLACER = """
import sys
from pathlib import Path
from coopctl.report.output_folder import OutputFolder
target, count = Path(sys.argv[1]), int(sys.argv[2])
for k in range(1, count + 1):
    def write(folder, k=k):
        for i in range(40):
            (folder / f"part{i}.txt").write_text(str(k))
    OutputFolder(target, "run", None).write(write)
    print(k, flush=True)
"""


def folder_generation(folder: Path) -> int:
    """Which write a folder of :data:`REPLACER`'s is, checked whole."""
    values = {(folder / f"part{i}.txt").read_text() for i in range(40)}
    marker = json.loads((folder / MARKER).read_text())
    assert len(values) == 1 and len(marker["files"]) == 40
    return int(values.pop())


@pytest.mark.parametrize("exchange", [True, False], ids=["exchange", "two renames"])
def test_replacing_a_folder_in_a_loop_killed_at_random_instants(tmp_path, exchange):
    """The replacement itself, a hundred times a second, killed at 10 random instants: the
    folder is always one whole write, and the next write recovers what the kill left —
    with the atomic exchange and with the two renames of systems without it."""
    target = tmp_path / "target"
    OutputFolder(target, "run", None).write(lambda f: [(f / f"part{i}.txt").write_text("0") for i in range(40)])
    script = REPLACER if exchange else "import coopctl.model_format.staging as s\ns._exchange = lambda a, b: False\n" + REPLACER
    rng = np.random.default_rng(3)
    for _ in range(10):
        process = subprocess.Popen([sys.executable, "-c", script, str(target), "1000000"], cwd=PROJECT,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        process.stdout.readline()                             # imported, one write done
        time.sleep(rng.uniform(0.0, 0.05))
        process.kill()
        process.wait()
        if target.exists() or exchange:
            folder_generation(target)
        else:                                                  # between the two renames
            assert len(leftovers(tmp_path)) == 1
    OutputFolder(target, "run", None)                        # recovers
    folder_generation(target)
    assert leftovers(tmp_path) == []


def _stranded(tmp_path: Path, complete: bool, parts: tuple[str, ...], pid: int) -> Path:
    """A staging folder of target ``run`` as a process ``pid`` would leave it."""
    folder = tmp_path / f".run.coopctl-{pid}-1-abcdefgh"
    folder.mkdir()
    owner = {**staging._me(), "pid": pid, "process_start": staging._process_start(pid) or 1, "target": "run",
             "complete": complete}
    (folder / "owner.json").write_text(json.dumps(owner))
    for part in parts:
        OutputFolder(folder / part, "run", None).write(lambda f, p=part: (f / "which.txt").write_text(p))
    return folder


def _dead_pid() -> int:
    child = subprocess.Popen(["true"])
    child.wait()
    return child.pid


def test_recovery_of_each_state_a_kill_can_leave(tmp_path, caplog):
    """Each state: the target missing with a complete new content (two renames, killed between
    them: the new one is put in place), missing with the previous only (put back), present
    with either (the staging folder removed), an unfinished new content (removed whole)."""
    target = tmp_path / "run"
    cases = [(False, True, ("new", "previous"), "new", "put its complete new content in place"),
             (False, True, ("previous",), "previous", "put the previous content back"),
             (True, True, ("new",), "target", "removed its staging folder"),
             (True, False, ("new",), "target", "removed its staging folder")]
    for exists, complete, parts, expected, action in cases:
        if exists:
            OutputFolder(target, "run", None).write(lambda f: (f / "which.txt").write_text("target"))
        _stranded(tmp_path, complete, parts, _dead_pid())
        caplog.clear()
        OutputFolder(target, "run", None)
        err = [record.getMessage() for record in caplog.records]
        assert len(err) == 1 and action in err[0] and "is gone" in err[0], err
        assert (target / "which.txt").read_text() == expected and leftovers(tmp_path) == []
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
        shutil.rmtree(target)


def test_live_processes_and_foreign_folders_are_left_alone(tmp_path, caplog):
    """A staging folder of a live process, of another host, or without coopctl's owner record
    (whatever its name) is not touched."""
    live = _stranded(tmp_path, True, ("new",), os.getpid())
    other = _stranded(tmp_path, True, ("new",), _dead_pid())
    record = json.loads((other / "owner.json").read_text())
    (other / "owner.json").write_text(json.dumps({**record, "host": "another-host"}))
    mine = tmp_path / ".run.coopctl-1-1-mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's")
    before = leftovers(tmp_path)
    OutputFolder(tmp_path / "run", "run", None)
    assert leftovers(tmp_path) == before and not caplog.records
    assert (mine / "notes.txt").read_text() == "the user's"


def test_a_killed_plot_leaves_nothing_the_next_command_refuses(tmp_path, capsys):
    """``coopctl plot`` writes into a staging folder inside the results folder: a stranded
    one (its process gone) is removed by the next command, which then runs."""
    out = tmp_path / "run"
    assert run_cli(capsys, "run", "paper", "--duration", "0.2", *QUICK, "--no-figures", "--out", str(out))[0] == 0
    inside = out / f".coopctl-{_dead_pid()}-1-abcdefgh"
    inside.mkdir()
    (inside / "owner.json").write_text(json.dumps({**staging._me(), "pid": _dead_pid(), "process_start": 1,
                                                   "target": "run", "complete": False}))
    (inside / "new").mkdir()
    (inside / "new" / "top_view.png").write_bytes(b"half a figure")
    status, _, err = run_cli(capsys, "plot", str(out))
    assert status == 0 and "recovered an interrupted update" in err
    assert leftovers(out) == [] and (out / "top_view.png").read_bytes().startswith(b"\x89PNG")


def test_the_exchange_is_atomic_and_falls_back_where_the_system_cannot(tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    if sys.platform.startswith("linux"):
        assert staging._exchange(a, b)
        assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"
    with pytest.raises(OSError) as error:
        staging._exchange(tmp_path / "missing", b)
    assert error.value.errno == errno.ENOENT
    monkeypatch.setattr(staging, "_exchange", lambda x, y: False)
    target = tmp_path / "run"
    for k in range(2):
        OutputFolder(target, "run", None).write(lambda f, k=k: (f / "which.txt").write_text(str(k)))
    assert (target / "which.txt").read_text() == "1" and leftovers(tmp_path) == []


@pytest.mark.slow
def test_a_generation_killed_at_random_instants_leaves_the_previous_model_or_the_new(tmp_path):
    """``modelgen generate --out`` killed anywhere: the folder is a whole model (every file as
    its manifest records), and the next generation runs into it."""
    from coopctl.model_format.manifest import load_manifest

    model = tmp_path / "model"
    command = [sys.executable, "-m", "modelgen", "generate", str(PROJECT / "modelgen" / "robots" / "paper.toml"),
               "--out", str(model), "--force"]
    started = time.monotonic()
    assert subprocess.run(command, cwd=PROJECT, capture_output=True).returncode == 0
    whole = time.monotonic() - started
    rng = np.random.default_rng(4)
    for _ in range(3):
        process = subprocess.Popen(command, cwd=PROJECT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.3 * whole, 1.1 * whole))
        process.kill()
        process.wait()
        load_manifest(model)                                       # whole, or StaleModelError
    assert subprocess.run(command, cwd=PROJECT, capture_output=True).returncode == 0
    assert leftovers(tmp_path) == [] and sorted(p.name for p in model.iterdir()) == \
        ["manifest.json", "paper_kernels.c", "paper_kernels.casadi"]
