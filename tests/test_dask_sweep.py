"""Sweeps on Dask: a scheduler and two workers started here with the environment's `dask`
command (on 127.0.0.1), and a local cluster of worker processes, give the same sweep.csv as
one thread; each worker sets a scenario up once; Ctrl-C, bad options and a mismatched
cluster are handled."""
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import distributed                                 # the dask extra, which `make` installs
import pytest

from conftest import PROJECT, run_module
from coopctl.studies import dask_sweep
from coopctl.cli import main
from coopctl.studies.dask_sweep import dask_client, run_plan_on_cluster
from coopctl.model_format.errors import InputError
from coopctl.scenario.scenario_file import load_scenario
from coopctl.sim.setup import setup
from coopctl.studies.sweep import GROUP, BatchResult, SweepPlan, run_plan, sweep_table

DASK = Path(sys.executable).parent / "dask"
QUICK = ["--duration", "1.5", "--window", "0.5", "1.5"]
RUNS = 2 * GROUP + 3                                  # three groups, the last one short
SEED = 6


@pytest.fixture(scope="module")
def base():
    return setup(load_scenario("paper", {"duration": 1.5, "metrics": {"window": [0.5, 1.5]}}))


@pytest.fixture(scope="module")
def one_thread(base) -> str:
    plan = SweepPlan(((),), RUNS, 0.3, SEED)
    return sweep_table(BatchResult.collected(lambda sink: run_plan(base, plan, threads=1, sink=sink)), plan)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1 (ports chosen by the
    system, dashboards off and any HTTP endpoint on loopback), stopped after the tests."""
    folder = tmp_path_factory.mktemp("dask")
    file = folder / "scheduler.json"
    env = {**os.environ, "DASK_TEMPORARY_DIRECTORY": str(folder)}
    local = ["--host", "127.0.0.1", "--no-dashboard", "--dashboard-address", "127.0.0.1:0"]
    processes = [subprocess.Popen([str(DASK), "scheduler", *local, "--port", "0", "--scheduler-file", str(file)],
                                  env=env, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        for _ in range(2):
            processes.append(subprocess.Popen([str(DASK), "worker", "--scheduler-file", str(file), *local,
                                               "--nthreads", "1", "--no-nanny"], env=env, cwd=folder,
                                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        address = json.loads(file.read_text())["address"]
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for process in reversed(processes):                     # the workers, then the scheduler
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_a_sweep_on_a_running_cluster_equals_one_thread(scheduler, base, one_thread, tmp_path):
    assert scheduler.startswith("tcp://127.0.0.1:")
    out = tmp_path / "sweep"
    result = run_module("coopctl", "sweep", "paper", "--n", str(RUNS), "--seed", str(SEED), *QUICK,
                        "--dask", scheduler, "--out", str(out),
                        env={"TQDM_DELAY": "0"})                 # the bar however fast the sweep
    assert result.returncode == 0, result.stderr
    assert (out / "sweep.csv").read_text() == one_thread
    summary = json.loads((out / "summary.json").read_text())
    assert summary["workers"] == 2 and scheduler in summary["runner"] and summary["runs"] == RUNS
    assert f"{RUNS}/{RUNS}" in result.stderr                     # the progress bar, over runs

    def kept_setups() -> int:                                  # runs on a worker
        from coopctl.studies import dask_sweep
        return len(dask_sweep._SETUPS)

    plan = SweepPlan(((),), RUNS, 0.3, SEED)
    with dask_client(scheduler) as (client, _):                 # another client, the same workers
        again = BatchResult.collected(lambda sink: run_plan_on_cluster(client, base, plan, sink=sink))
        kept = client.run(kept_setups)
    assert sweep_table(again, plan) == one_thread
    assert sorted(kept.values()) == [1, 1]                      # both worked, each set up once


def test_a_local_cluster_of_two_worker_processes(base, one_thread):
    """Two processes (not this one), scheduler and workers on 127.0.0.1, the same bytes as
    one thread, and nothing left running afterwards."""
    plan = SweepPlan(((),), RUNS, 0.3, SEED)
    with dask_client("local", 2) as (client, runner):
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
        workers = client.scheduler_info()["workers"]
        assert len(workers) == 2 and all(w.startswith("tcp://127.0.0.1:") for w in workers)
        pids = set(client.run(os.getpid).values())
        assert len(pids) == 2 and os.getpid() not in pids
        thresholds = client.run(lambda: os.environ.get("MALLOC_MMAP_THRESHOLD_"))
        assert set(thresholds.values()) == {str(dask_sweep.WORKER_MMAP_THRESHOLD)}
        result = BatchResult.collected(lambda sink: run_plan_on_cluster(client, base, plan, runner=runner, sink=sink))
    assert sweep_table(result, plan) == one_thread and result.ran.workers == 2
    deadline = time.monotonic() + 10
    while any(Path(f"/proc/{pid}").exists() for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(Path(f"/proc/{pid}").exists() for pid in pids)


def test_ctrl_c_cancels_the_cluster_runs_and_writes_what_finished(tmp_path):
    """Ctrl-C in a terminal reaches the whole process group: coopctl cancels what is left,
    writes the finished runs and exits 130; no worker prints a traceback."""
    out = tmp_path / "sweep"
    process = subprocess.Popen([sys.executable, "-m", "coopctl", "sweep", "paper", "--n", "800",
                                "--duration", "2", "--window", "1", "2", "--dask", "local", "--workers", "2",
                                "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               cwd=PROJECT, start_new_session=True,
                               env={**os.environ, "TQDM_DELAY": "0"})   # the bar from the first group
    seen = b""
    deadline = time.monotonic() + 60
    while f"{GROUP}/800".encode() not in seen and time.monotonic() < deadline:
        chunk = os.read(process.stderr.fileno(), 4096)
        if not chunk:
            break
        seen += chunk
    os.killpg(process.pid, signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    stderr = seen + stderr
    assert process.returncode == 130, stderr.decode()
    assert b"Traceback" not in stderr and b"KeyboardInterrupt" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    rows = (out / "sweep.csv").read_text().splitlines()[1:]
    assert summary["interrupted"] is True and len(rows) == 800
    assert GROUP <= summary["completed"] < 800
    assert sum('"interrupted' in r for r in rows) == 800 - summary["completed"]


@pytest.mark.parametrize("options, named", [
    (["--dask", "nonsense"], "--dask"), (["--dask", "tcp://127.0.0.1"], "--dask"),
    (["--dask", "tcp://127.0.0.1:99999"], "--dask"), (["--dask", "local", "--workers", "0"], "--workers"),
])
def test_bad_dask_options_are_refused(options, named, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["sweep", "paper", *options])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and named in err and "Traceback" not in err


@pytest.mark.parametrize("options, named", [
    (["--workers", "2"], "option --workers"), (["--dask", "local", "--threads", "2"], "option --threads"),
])
def test_options_that_do_not_go_together_are_refused(options, named, capsys, tmp_path):
    assert main(["sweep", "paper", *options, "--out", str(tmp_path / "out")]) == 2
    assert named in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_an_unreachable_scheduler_is_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(dask_sweep, "CONNECT_TIMEOUT_S", 1.0)
    address = f"tcp://127.0.0.1:{_free_port()}"
    assert main(["sweep", "paper", "--n", "2", *QUICK, "--dask", address, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "option --dask" in err and "cannot reach" in err and address in err
    assert not (tmp_path / "out").exists()


def test_workers_with_other_models_are_refused(scheduler, base, monkeypatch):
    """The workers' robot models must be this process's: here this process pretends its
    model differs (the workers compute their own digests)."""
    monkeypatch.setattr(dask_sweep, "_model_digests", lambda models: {m: "another" for m in models})
    with dask_client(scheduler) as (client, _):
        with pytest.raises(InputError, match="has another version of the robot model"):
            run_plan_on_cluster(client, base, SweepPlan(((),), 2, 0.3, 0), sink=print)


def test_without_dask_the_option_says_what_to_install(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)          # import distributed fails
    assert main(["sweep", "paper", "--n", "2", *QUICK, "--dask", "local", "--out", str(tmp_path / "o")]) == 2
    assert "pip install 'coopctl[dask]'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
