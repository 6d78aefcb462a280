"""The terminal never costs a result: a closed or full stdout, an ASCII locale, a latin-1
terminal, any TQDM_* setting — the results are written, the exit status is the run's, output
that cannot be encoded is replaced, and every file is read and written as UTF-8 whatever the
locale."""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import PROJECT, ROBOTS

QUICK = ["run", "paper", "--duration", "0.2", "--window", "0", "0.2", "--no-figures"]


def _coopctl(args: list[str], env: dict | None = None, **options) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coopctl", *args], cwd=PROJECT, env={**os.environ, **(env or {})},
                          **{"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, **options})


def _written(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text(encoding="utf-8"))


def test_a_pipe_closed_after_one_line_costs_nothing(tmp_path):
    """``coopctl run paper | head -1``: the reader goes away after the first line."""
    out = tmp_path / "run"
    process = subprocess.Popen([sys.executable, "-m", "coopctl", *QUICK, "--out", str(out)], cwd=PROJECT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    first = process.stdout.readline()
    process.stdout.close()                                     # what head does after its line
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 0, err
    assert first.startswith(b"paper (adaptive") and "Traceback" not in err and "error" not in err
    assert _written(out)["completed"] is True


def test_a_full_device_as_stdout_costs_nothing(tmp_path):
    out = tmp_path / "run"
    with open("/dev/full", "w") as full:
        result = _coopctl([*QUICK, "--out", str(out)], stdout=full, stderr=subprocess.PIPE)
    err = result.stderr.decode()
    assert result.returncode == 0 and "Traceback" not in err
    assert "standard output cannot be written (No space left on device)" in err
    assert _written(out)["completed"] is True


@pytest.mark.parametrize("env", [{"LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0"},
                                 {"PYTHONIOENCODING": "latin-1"},
                                 {"PYTHONIOENCODING": "ascii:strict"}],
                         ids=["ascii locale", "latin-1", "strict ascii"])
def test_any_encoding_runs_and_replaces_what_it_cannot_show(tmp_path, env):
    out = tmp_path / "run"
    result = _coopctl([*QUICK, "--out", str(out)], env=env)
    err = result.stderr.decode()
    assert result.returncode == 0 and "Traceback" not in err, err
    first = result.stdout.splitlines()[0]
    assert first == b"paper (adaptive, ? = 0.5, ? paper): completed"      # Γ and κ replaced
    assert _written(out)["completed"] is True


def test_an_ascii_locale_reads_every_kind_of_file(tmp_path):
    """The shipped scenario, a sweep, a model's description and generation, in LC_ALL=C
    without Python's UTF-8 mode (files in the locale's codec would be ASCII)."""
    env = {"LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0"}
    sweep = _coopctl(["sweep", "paper", "--n", "2", "--duration", "0.1", "--window", "0", "0.1", "--no-figures",
                      "--out", str(tmp_path / "sweep")], env=env)
    assert sweep.returncode == 0, sweep.stderr.decode()
    info = _coopctl(["info", "paper"], env=env)
    assert info.returncode == 0 and b"base parameters" in info.stdout, info.stderr.decode()
    generate = subprocess.run([sys.executable, "-m", "modelgen", "generate", str(ROBOTS / "paper.toml"), "--out",
                               str(tmp_path / "model")], cwd=PROJECT, capture_output=True,
                              env={**os.environ, **env})
    assert generate.returncode == 0 and (tmp_path / "model" / "manifest.json").exists(), generate.stderr.decode()


@pytest.mark.parametrize("env", [{"TQDM_DISABLE": "1", "TQDM_DELAY": "0"}, {"TQDM_DELAY": "abc"},
                                 {"TQDM_DELAY": "-1"}, {"TQDM_MININTERVAL": "x", "TQDM_DELAY": "0"}],
                         ids=["disabled", "delay not a number", "negative delay", "bad interval"])
def test_any_tqdm_setting_runs(tmp_path, env):
    """The progress bar, shown at once (``TQDM_DELAY=0``) or never, whatever tqdm is told."""
    out = tmp_path / "run"
    result = _coopctl(["run", "paper", "--duration", "1.5", "--window", "0", "1.5", "--no-figures", "--out", str(out)],
                      env=env)
    assert result.returncode == 0 and b"Traceback" not in result.stderr, result.stderr.decode()
    assert _written(out)["completed"] is True


def _opens_text(node: ast.Call) -> str | None:
    """The name of a call that opens a file as text in the locale's codec: ``read_text()``,
    ``write_text(text)``, ``open(path[, mode])`` or ``path.open([mode])`` without
    ``encoding=`` and not in a binary mode; None for any other call."""
    function = node.func
    name = function.attr if isinstance(function, ast.Attribute) else getattr(function, "id", None)
    keywords = {k.arg: k.value for k in node.keywords}
    if name not in ("read_text", "write_text", "open") or "encoding" in keywords:
        return None
    if len(node.args) > {"read_text": 0, "write_text": 1, "open": 2}[name]:
        return None                                 # the encoding given by position (or another function)
    if name == "open":
        if isinstance(function, ast.Attribute) and not (isinstance(function.value, ast.Name)
                                                        and function.value.id in ("path", "source", "folder")):
            return None                             # a zip member's, an os file descriptor's: bytes
        at = 1 if isinstance(function, ast.Name) else 0
        mode = keywords.get("mode", node.args[at] if len(node.args) > at else None)
        if isinstance(mode, ast.Constant) and "b" in str(mode.value):
            return None
    return name


def test_every_text_file_is_opened_with_its_encoding():
    """No file of coopctl's or modelgen's is read or written in the locale's codec: each call
    that opens text names ``encoding=`` (or opens bytes)."""
    missing = [f"{path.relative_to(PROJECT)}:{node.lineno} {_opens_text(node)}"
               for package in ("coopctl", "modelgen") for path in (PROJECT / package).rglob("*.py")
               for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
               if isinstance(node, ast.Call) and _opens_text(node)]
    assert missing == []
