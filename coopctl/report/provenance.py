"""Where a result came from: the ``provenance`` of every ``summary.json``.

coopctl's version and, run from a checkout, its git commit (read from git's own files: no
``git`` is called); the command line; the SHA-256 of the scenario file, of each robot file and
generated model's manifest (and of the sweep file); the versions of Python and the numerics
(and of MuJoCo when it is the plant); when the command started (UTC) and on what platform.
"""
from __future__ import annotations

import hashlib
import platform
import re
import sys
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path

from coopctl.model_format.manifest import MANIFEST
from coopctl.sim.description import Scenario

CHECKOUT = Path(__file__).resolve().parents[2]
"""The folder that holds the ``coopctl`` package: a checkout when it holds ``.git`` too."""
_COMMIT = re.compile(r"[0-9a-f]{40}([0-9a-f]{24})?")


def git_commit(root: Path = CHECKOUT) -> str | None:
    """The commit checked out in ``root`` — a repository, or a worktree whose ``.git`` file
    names its git folder — from HEAD, the loose refs or ``packed-refs``; None when ``root`` is
    no checkout or its HEAD names no commit yet."""
    dot = root / ".git"
    try:
        if dot.is_file():
            pointer = dot.read_text(encoding="utf-8").strip()
            if not pointer.startswith("gitdir:"):
                return None
            gitdir = (root / pointer.removeprefix("gitdir:").strip()).resolve()
        elif dot.is_dir():
            gitdir = dot
        else:
            return None
        common = gitdir
        if (gitdir / "commondir").is_file():            # a worktree: its refs live in the main git folder
            common = (gitdir / (gitdir / "commondir").read_text(encoding="utf-8").strip()).resolve()
        head = (gitdir / "HEAD").read_text(encoding="utf-8").strip()
        if not head.startswith("ref:"):
            return head if _COMMIT.fullmatch(head) else None
        ref = head.removeprefix("ref:").strip()
        for folder in (gitdir, common):
            if (folder / ref).is_file():
                commit = (folder / ref).read_text(encoding="utf-8").strip()
                return commit if _COMMIT.fullmatch(commit) else None
        if (common / "packed-refs").is_file():
            for line in (common / "packed-refs").read_text(encoding="utf-8").splitlines():
                fields = line.split()
                if len(fields) == 2 and fields[1] == ref and _COMMIT.fullmatch(fields[0]):
                    return fields[0]
    except (OSError, UnicodeDecodeError):
        return None
    return None


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _files(paths: Sequence[Path]) -> list[dict]:
    """Each distinct file once, in order: its path and SHA-256."""
    return [{"path": str(path), "sha256": sha256(path)} for path in dict.fromkeys(paths)]


def provenance(scenario: Scenario, command_line: Sequence[str], started: datetime, plant: str = "model",
               sweep_file: Path | None = None) -> dict:
    """The ``provenance`` of a summary of ``scenario`` run on ``plant`` by ``command_line``,
    started at ``started`` (UTC)."""
    import casadi
    import numpy

    robots = scenario.controller.robots
    versions = {"python": platform.python_version(), "casadi": casadi.__version__, "numpy": numpy.__version__}
    if plant == "mujoco":
        import mujoco
        versions["mujoco"] = mujoco.__version__
    files = {"scenario": _files([Path(scenario.source).resolve()])[0],
             "robot_files": _files([r.robot_file for r in robots if r.robot_file is not None]),
             "model_manifests": _files([Path(r.model) / MANIFEST for r in robots])}
    if sweep_file is not None:
        files["sweep_file"] = _files([Path(sweep_file).resolve()])[0]
    version = sys.modules["coopctl"].__version__    # the package's face, loaded before any of its modules
    return {"coopctl": version, "git_commit": git_commit(), "command_line": list(command_line),
            "started_utc": started.astimezone(timezone.utc).isoformat(timespec="seconds"),
            "platform": platform.platform(), "versions": versions, "files": files}
