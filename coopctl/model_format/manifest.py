"""A generated model's ``manifest.json``: its schema, and the checks by content hash.

modelgen writes the manifest beside the files it generates; it records, among the model's
definitions, the SHA-256 of the robot file it was generated from, of the generator's own
sources, and of every generated file. Two checks use it:

- :func:`check_files` (the runtime's): every generated file hashes to what the manifest
  recorded, and, when the robot file is known (a scenario names it), so does the robot file.
  Nothing else — the runtime needs neither the generator nor its sources.
- the generator's own check (``python -m modelgen generate``) adds its sources' hash: a
  changed generator makes every model stale, and regenerating is its job.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from coopctl.model_format.errors import StaleModelError

MANIFEST = "manifest.json"
MANIFEST_VERSION = 2
"""2: the robot file is recorded by name and hash only (models move with their folders)."""
REGENERATE = "run `python -m modelgen generate ROBOT.toml` (`make generate` for the paper robot)"


def kernels_stem(robot: str) -> str:
    """The name, without suffix, of a model's generated C and serialized functions."""
    return f"{robot}_kernels"


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_manifest(directory: Path) -> dict:
    """The manifest of ``directory``, or :class:`StaleModelError` saying why there is none."""
    path = Path(directory) / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise StaleModelError(f"no {MANIFEST} in {directory}; {REGENERATE}") from None
    except (OSError, ValueError) as error:
        raise StaleModelError(f"unreadable {path} ({error}); {REGENERATE}") from None
    if not isinstance(manifest, dict) or manifest.get("manifest_version") != MANIFEST_VERSION:
        raise StaleModelError(f"{path} is not a version-{MANIFEST_VERSION} model manifest; {REGENERATE}")
    return manifest


def check_files(directory: Path, manifest: dict, robot_file: Path | None = None) -> str | None:
    """None when every generated file of ``directory`` (and ``robot_file``, if given) hashes
    to what ``manifest`` recorded, else what differs."""
    if robot_file is not None and sha256(robot_file) != manifest.get("robot_file_sha256"):
        return (f"the robot file {robot_file} changed since {directory} was generated from it")
    for name, digest in manifest.get("sources", {}).items():
        path = Path(directory) / name
        if not path.is_file():
            return f"{path} is missing"
        if sha256(path) != digest:
            return f"{path} was modified after generation"
    return None


def load_manifest(directory: Path, robot_file: Path | None = None) -> dict:
    """The manifest of a model whose files are as generated, or :class:`StaleModelError`
    saying what to run."""
    manifest = read_manifest(directory)
    problem = check_files(directory, manifest, robot_file)
    if problem is not None:
        raise StaleModelError(f"generated model {directory} is stale or incomplete: {problem}; "
                              f"{REGENERATE}")
    return manifest
