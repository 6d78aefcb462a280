"""Every input path refuses what it cannot use with exit 2 and one line naming the file, the
key and the cause, before any long work: a named pipe, a device or a folder where a file is
read (never waited on, never read without end), files beyond their size bound, documents
nested too deep, results arrays of the wrong dtype, shape or size (from their headers, before
loading), summaries and tables the figures cannot use, malformed cache entries (rebuilt),
integers beyond their bound ("at most N"), windows outside the run, output names too long
for their staging folder — and ``modelgen generate --out`` writes only where its own manifest
proves it wrote before."""
from __future__ import annotations

import io
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import PROJECT, ROBOTS, run_cli, run_module, scenario_text, write_scenario

QUICK = ["--duration", "0.2", "--window", "0", "0.2"]


@pytest.fixture(autouse=True)
def no_hang():
    """Reading a pipe would wait for ever: a test that blocks fails after 60 s instead."""
    def timeout(signum, frame):
        raise TimeoutError("blocked reading an input")
    previous = signal.signal(signal.SIGALRM, timeout)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, previous)


def refused(capsys, *args, where: str = "", why: str = "") -> str:
    """Run ``coopctl ARGS``: exit 2, one line of error naming ``where`` and ``why``, no output."""
    status, out, err = run_cli(capsys, *args)
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert status == 2 and len(lines) == 1 and where in lines[0] and why in lines[0], err
    assert "Traceback" not in err and not out
    return lines[0]


@pytest.fixture
def fifo(tmp_path) -> Path:
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)
    return path


# ---- not a regular file ---------------------------------------------------------------

def test_a_pipe_a_device_and_a_folder_named_as_a_scenario(capsys, tmp_path, fifo):
    refused(capsys, "run", str(fifo), where=str(fifo), why="is a named pipe (FIFO), not a scenario file")
    refused(capsys, "check", "/dev/zero", where="/dev/zero", why="is a character device")
    refused(capsys, "run", str(tmp_path), where=str(tmp_path), why="is a folder, not a scenario file")


def test_a_pipe_named_as_the_robot_file_of_a_scenario_or_the_scenario_of_a_sweep(capsys, tmp_path, fifo):
    scenario = write_scenario(tmp_path, scenario_text((f'robot_file = "{ROBOTS / "paper.toml"}"',
                                                       f'robot_file = "{fifo}"')))
    refused(capsys, "check", str(scenario), where="robot_file", why="is a named pipe (FIFO), not a robot file")
    sweep = tmp_path / "grid.toml"
    sweep.write_text(f'scenario = "{fifo.name}"\nruns_per_point = 2\n[axes]\nK_p = [1.0, 2.0]\n', encoding="utf-8")
    refused(capsys, "check", str(sweep), where="[scenario]", why="is a named pipe (FIFO)")


def test_pipes_and_devices_named_to_modelgen(tmp_path, fifo):
    for robot in (fifo, Path("/dev/zero")):
        result = run_module("modelgen", "generate", str(robot), "--out", str(tmp_path / "model"))
        assert result.returncode == 2 and "not a regular file" in result.stderr and "Traceback" not in result.stderr
    urdf_robot = tmp_path / "robot.toml"
    urdf = tmp_path / "arm.urdf"
    os.mkfifo(urdf)
    text = (ROBOTS / "ur5_base.toml").read_text(encoding="utf-8")
    urdf_robot.write_text(text.replace("package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf",
                                       "arm.urdf"), encoding="utf-8")
    result = run_module("modelgen", "generate", str(urdf_robot), "--out", str(tmp_path / "model"))
    assert result.returncode == 2 and "is a named pipe (FIFO), not a URDF file" in result.stderr, result.stderr
    assert not (tmp_path / "model").exists()


def test_pipes_and_devices_named_as_outputs(capsys, tmp_path, fifo):
    refused(capsys, "run", "paper", *QUICK, "--out", str(fifo), where="--out", why="is a named pipe (FIFO)")
    refused(capsys, "mjcf", "paper", "--out", str(fifo), where="--out", why="is a named pipe (FIFO)")
    refused(capsys, "mjcf", "paper", "--out", "/dev/zero", where="--out", why="is a character device")
    refused(capsys, "plot", str(fifo), where=str(fifo), why="is a named pipe (FIFO), not a results folder")
    for command in (["urdf", str(ROBOTS / "paper.toml")], ["generate", str(ROBOTS / "paper.toml")]):
        result = run_module("modelgen", *command, "--out", str(fifo))
        assert result.returncode == 2 and "is a named pipe (FIFO)" in result.stderr, result.stderr


# ---- size and depth -----------------------------------------------------------------------

def test_a_file_beyond_its_size_bound(capsys, tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(PAPER_TEXT + ("# padding\n" * (17 * 2**20 // 10)), encoding="utf-8")
    refused(capsys, "run", str(big), where=str(big), why="is larger than 16 MiB")


PAPER_TEXT = scenario_text()


@pytest.mark.parametrize("depth", [40, 5000])
def test_documents_nested_too_deep(capsys, tmp_path, depth):
    deep = "[" * depth + "1.0" + "]" * depth
    scenario = write_scenario(tmp_path, PAPER_TEXT.replace("[metrics]", f"deep = {deep}\n[metrics]", 1))
    refused(capsys, "run", str(scenario), where=str(scenario), why="nests tables or arrays more than 32 deep")
    robot = tmp_path / "robot.toml"
    robot.write_text((ROBOTS / "paper.toml").read_text(encoding="utf-8") + f"\ndeep = {deep}\n", encoding="utf-8")
    result = run_module("modelgen", "generate", str(robot), "--out", str(tmp_path / "model"))
    assert result.returncode == 2 and "nests tables or arrays more than 32 deep" in result.stderr


# ---- results read back ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    from coopctl.cli import main

    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(["run", "paper", *QUICK, "--no-figures", "--out", str(out)]) == 0
    return out


def _damaged(finished_run: Path, tmp_path: Path, change) -> Path:
    """A copy of the finished run whose trajectory.npz has ``change(arrays)`` applied."""
    copy = tmp_path / "damaged"
    shutil.copytree(finished_run, copy)
    with np.load(copy / "trajectory.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    change(arrays)
    np.savez(copy / "trajectory.npz", **arrays)
    return copy


@pytest.mark.parametrize("change, key, why", [
    (lambda a: a.update(x_o=a["x_o"][:, 0]), "x_o", "expected 2 dimensions"),
    (lambda a: a.update(t=np.array(1.0)), "t", "expected 1 dimensions"),
    (lambda a: a.update(t=a["t"].astype(str)), "t", "expected float64 numbers"),
    (lambda a: a.update(q=a["q"][:-1]), "q", "does not agree with the other arrays' N"),
    (lambda a: a.update(theta_names=np.arange(21.0)), "theta_names", "expected text"),
    (lambda a: a.update(e_o=np.zeros((len(a["t"]), 9))), "e_o", "at most 6 columns"),
    (lambda a: a.pop("tau"), "tau", "missing array"),
    (lambda a: a.update(extra=np.zeros(3)), "extra", "does not agree"),
], ids=["1-d x_o", "0-d t", "text t", "short q", "numeric names", "wide e_o", "no tau", "foreign array"])
def test_trajectory_arrays_of_the_wrong_dtype_or_shape(capsys, finished_run, tmp_path, change, key, why):
    copy = _damaged(finished_run, tmp_path, change)
    refused(capsys, "plot", str(copy), where=f"[{key}]", why=why)


def test_an_array_whose_header_declares_8_gib_is_refused_in_bounded_memory(finished_run, tmp_path):
    """An 8 GiB array declared in a small file is refused before anything is unpacked: the
    process that refuses it stays far below that size."""
    copy = tmp_path / "huge"
    shutil.copytree(finished_run, copy)
    with np.load(copy / "trajectory.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    with zipfile.ZipFile(copy / "trajectory.npz", "w", zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            buffer = io.BytesIO()
            if name == "x_o":
                np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False,
                                                              "shape": (len(arrays["t"]), 2**30 // len(arrays["t"]))})
                buffer.write(b"\0" * 4096)
            else:
                np.lib.format.write_array(buffer, array)
            archive.writestr(f"{name}.npy", buffer.getvalue())
    script = ("import resource, sys\nfrom coopctl.cli import main\ncode = main(['plot', sys.argv[1]])\n"
              "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\nsys.exit(code)")
    result = subprocess.run([sys.executable, "-c", script, str(copy)], capture_output=True, text=True, cwd=PROJECT)
    assert result.returncode == 2 and "[x_o]" in result.stderr and "but the archive holds" in result.stderr, result.stderr
    assert int(result.stdout.split()[-1]) < 1_000_000                 # kB: under 1 GB


def test_arrays_larger_than_half_the_memory_available_are_refused_before_loading(capsys, finished_run,
                                                                                 monkeypatch):
    import coopctl.report.checked as checked

    monkeypatch.setattr(checked, "available_memory", lambda: 100_000)       # bytes
    refused(capsys, "plot", str(finished_run), where="trajectory.npz", why="more than half the memory available")


def test_a_summary_nested_too_deep_or_of_the_wrong_types(capsys, finished_run, tmp_path):
    copy = tmp_path / "summary"
    shutil.copytree(finished_run, copy)
    (copy / "summary.json").write_text("[" * 200_000 + "]" * 200_000, encoding="utf-8")
    refused(capsys, "plot", str(copy), where="summary.json", why="more than 32 deep")
    data = json.loads((finished_run / "summary.json").read_text(encoding="utf-8"))
    for key, value, why in (("adaptive", "yes", "expected true or false"), ("scenario", 5, "expected text")):
        (copy / "summary.json").write_text(json.dumps({**data, key: value}), encoding="utf-8")
        refused(capsys, "plot", str(copy), where=f"[{key}]", why=why)


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    from coopctl.cli import main

    out = tmp_path_factory.mktemp("finished") / "sweep"
    assert main(["sweep", "paper", "--n", "3", *QUICK, "--no-figures", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("value, why", [("inf", "expected a finite number ≥ 0"), ("-1", "expected a finite number ≥ 0"),
                                        ("1e999", "expected a finite number ≥ 0"), ("abc", "expected a finite number")])
def test_a_sweep_table_with_values_the_figures_cannot_use(capsys, finished_sweep, tmp_path, value, why):
    copy = tmp_path / "sweep"
    shutil.copytree(finished_sweep, copy)
    lines = (copy / "sweep.csv").read_text(encoding="utf-8").splitlines()
    cells = lines[1].split(",")
    cells[2] = value
    lines[1] = ",".join(cells)
    (copy / "sweep.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    refused(capsys, "plot", str(copy), where="[max_e_o_window]", why=why)


def test_a_sweep_table_of_huge_finite_values_is_drawn(capsys, finished_sweep, tmp_path):
    copy = tmp_path / "sweep"
    shutil.copytree(finished_sweep, copy)
    lines = (copy / "sweep.csv").read_text(encoding="utf-8").splitlines()
    cells = lines[1].split(",")
    cells[2] = "1e308"
    lines[1] = ",".join(cells)
    (copy / "sweep.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    status, out, err = run_cli(capsys, "plot", str(copy))
    assert status == 0 and "sweep_histograms.png" in out, err


@pytest.mark.parametrize("change, key, why", [
    (lambda s: s.pop("seed"), "seed", "missing"),
    (lambda s: s.update(runs="3"), "runs", "expected an integer ≥ 0"),
    (lambda s: s.update(runs=10**12), "runs", "at most 1000000000"),
    (lambda s: s.update(spread=None), "spread", "expected a finite number"),
    (lambda s: s.update(heatmap=[]), "heatmap", "expected a table"),
    (lambda s: s.update(heatmap={"values": [[1.0]], "x_values": [1.0], "y_values": [1.0], "x": "K_p", "y": "nope",
                                 "statistic": "median", "metric": "rms", "pooled_axes": []}, sweep="g",
                        runs_per_point=3), "heatmap.y", "expected one of"),
], ids=["no seed", "text runs", "huge runs", "null spread", "list heat map", "unknown axis"])
def test_a_sweep_summary_with_missing_or_mistyped_keys(capsys, finished_sweep, tmp_path, change, key, why):
    copy = tmp_path / "sweep"
    shutil.copytree(finished_sweep, copy)
    summary = json.loads((copy / "summary.json").read_text(encoding="utf-8"))
    change(summary)
    (copy / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    refused(capsys, "plot", str(copy), where=f"[{key}]", why=why)


# ---- the cache -------------------------------------------------------------------------------

def test_malformed_cache_index_entries_are_rebuilt(tmp_path):
    """An index entry that is not ``{"folder": "<stem>-<hash>"}`` (or names a folder outside the
    cache, or nests too deep) is rebuilt with a notice, and the run runs (the project's cache
    copied, so that nothing needs compiling)."""
    from conftest import PROJECT

    shutil.copytree(PROJECT / ".cache", tmp_path / "cache", symlinks=True)
    env = {"COOPCTL_CACHE": str(tmp_path / "cache")}
    first = run_module("coopctl", "run", "paper", *QUICK, "--no-figures", "--out", str(tmp_path / "a"), env=env)
    assert first.returncode == 0, first.stderr
    entries = list((tmp_path / "cache" / "closed_loops" / "index").glob("*.json"))
    for k, text in enumerate(('{"folder": 5}', '{"folder": "../../../etc"}', "[" * 5000)):
        for entry in entries:
            entry.write_text(text, encoding="utf-8")
        result = run_module("coopctl", "run", "paper", *QUICK, "--no-figures", "--out", str(tmp_path / f"b{k}"), env=env)
        assert result.returncode == 0 and "rebuilding it" in result.stderr and "Traceback" not in result.stderr, result.stderr
        assert any(e.read_text(encoding="utf-8").startswith('{"folder": "closed_loop_paper_m2-') for e in entries)


def test_cache_index_entries_of_other_types_are_refused_as_entries(tmp_path):
    """null, a list, a number: not an entry (the same check, without a run)."""
    from coopctl.symbolic.compiled import _indexed_folder

    entry = tmp_path / "index" / "e.json"
    entry.parent.mkdir()
    for text in ("null", "[]", "5", '{"folder": null}', '{"folder": "closed_loop_x-0123456789abcdef"}'):
        entry.write_text(text, encoding="utf-8")
        assert _indexed_folder(entry, "closed_loop_paper_m2") is None
    entry.write_text('{"folder": "closed_loop_paper_m2-0123456789abcdef"}', encoding="utf-8")
    assert _indexed_folder(entry, "closed_loop_paper_m2") == tmp_path / "closed_loop_paper_m2-0123456789abcdef"


# ---- numbers and names -----------------------------------------------------------------------

@pytest.mark.parametrize("option, value, most", [("--n", "10000000000", "1000000000"), ("--seed", str(10**30), str(2**63 - 1)),
                                                 ("--threads", "100000", "1024")])
def test_huge_integer_options_are_refused_with_their_bound(capsys, option, value, most):
    with pytest.raises(SystemExit) as exit_:
        from coopctl.cli import main
        main(["sweep", "paper", option, value])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and option in err and f"must be at most {most}" in err


def test_a_sweep_without_room_for_its_table_is_refused_before_it_runs(capsys, tmp_path, monkeypatch):
    """The table and the records of a sweep stream to disk: a file system with less room than
    they need (here, one that says 1 MB is free) is refused, naming the folder, nothing run."""
    from collections import namedtuple

    from coopctl.cli import main
    from coopctl.studies import run_records

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(run_records.shutil, "disk_usage", lambda path: usage(10**7, 9 * 10**6, 10**6))
    status = main(["sweep", "paper", "--n", "20000", "--duration", "0.01", "--window", "0", "0.01",
                   "--out", str(tmp_path / "big")])
    err = capsys.readouterr().err
    # per run: a record of 5 float64 (40 B) and a row of up to 59 B ('19999,1,' + 4 metrics of 11
    # characters, 3 commas, ',""\n'): ≈ 20000 × 99 B
    assert status == 2 and f"{tmp_path / 'big'}: a sweep of 20000 runs writes ≈ 0.00198 GB" in err
    assert "0.001 GB are free there" in err and not (tmp_path / "big").exists()


def test_huge_record_every_is_refused(capsys):
    with pytest.raises(SystemExit):
        from coopctl.cli import main
        main(["run", "paper", "--record-every", str(10**23)])
    assert "must be at most 1000000000" in capsys.readouterr().err


@pytest.mark.parametrize("keys, why", [("runs_per_point = 1000000000000", "must be at most 1e9"),
                                       ("runs_per_point = 600000000", "runs: a sweep has at most 1000000000"),
                                       ("runs_per_point = 2\nseed = 100000000000000000000", "must be at most")])
def test_huge_integers_in_a_sweep_file(capsys, tmp_path, keys, why):
    sweep = tmp_path / "grid.toml"
    sweep.write_text(f'scenario = "paper"\n{keys}\n[axes]\nK_p = [1.0, 2.0]\n', encoding="utf-8")
    refused(capsys, "check", str(sweep), where=str(sweep), why=why)


def test_a_window_outside_the_run_is_refused_before_it(capsys, tmp_path):
    scenario = write_scenario(tmp_path, scenario_text(("duration = 10.0", "duration = 1.0"),
                                                      ("window = [5.0, 10.0]", "window = [0.0, 1.0]")))
    refused(capsys, "run", str(scenario), "--window", "0.5", "100", "--out", str(tmp_path / "o"),
            where="option --window", why="ends after the run")
    assert not (tmp_path / "o").exists()


def test_an_output_name_too_long_for_its_staging_folder_is_refused_before_the_run(capsys, tmp_path):
    name = "r" * 230                                      # fits the file system, not with the staging suffix
    refused(capsys, "run", "paper", *QUICK, "--out", str(tmp_path / name), where="--out",
            why="its name is 230 bytes long")
    result = run_module("modelgen", "generate", str(ROBOTS / "paper.toml"), "--out", str(tmp_path / name))
    assert result.returncode == 2 and "at most" in result.stderr
    assert list(tmp_path.iterdir()) == []


# ---- modelgen generate --out -------------------------------------------------------------------

def test_generate_out_refuses_a_manifest_it_did_not_write(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "manifest.json").write_text('{"manifest_version": 2, "sources": {}}', encoding="utf-8")
    result = run_module("modelgen", "generate", str(ROBOTS / "paper.toml"), "--out", str(mine))
    assert result.returncode == 2 and "no manifest.json that proves modelgen wrote it" in result.stderr
    assert [p.name for p in mine.iterdir()] == ["manifest.json"]
    assert (mine / "manifest.json").read_text(encoding="utf-8") == '{"manifest_version": 2, "sources": {}}'


def test_generate_out_refuses_its_own_manifest_edited_and_a_users_file_beside_it(tmp_path):
    model = tmp_path / "model"
    assert run_module("modelgen", "generate", str(ROBOTS / "paper.toml"), "--out", str(model)).returncode == 0
    manifest = json.loads((model / "manifest.json").read_text(encoding="utf-8"))
    assert len(manifest["manifest_sha256"]) == 64
    (model / "notes.md").write_text("mine", encoding="utf-8")
    result = run_module("modelgen", "generate", str(ROBOTS / "paper.toml"), "--out", str(model), "--force")
    assert result.returncode == 2 and "notes.md" in result.stderr and "never replaces or deletes" in result.stderr
    (model / "notes.md").unlink()
    edited = {**manifest, "description": "edited by hand"}
    (model / "manifest.json").write_text(json.dumps(edited), encoding="utf-8")
    result = run_module("modelgen", "generate", str(ROBOTS / "paper.toml"), "--out", str(model), "--force")
    assert result.returncode == 2 and "proves modelgen wrote it" in result.stderr
    assert json.loads((model / "manifest.json").read_text(encoding="utf-8")) == edited
    (model / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")    # its own again
    result = run_module("modelgen", "generate", str(ROBOTS / "paper.toml"), "--out", str(model), "--force")
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]                   # no staging left
