"""Read a generated model's ``manifest.json`` and refuse it when it is stale.

A model is current when the robot file, the generator's sources and the generated files
all hash to what the manifest recorded. The check needs neither sympy nor the generator
to be imported: it hashes files.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

from coopctl.errors import StaleModelError

PROJECT_DIR = Path(__file__).resolve().parent.parent
REGENERATE = "run `make generate` (or `python -m modelgen generate ROBOT.toml`)"


def generator_dir() -> Path:
    spec = importlib.util.find_spec("modelgen")
    if spec is None or spec.origin is None:
        raise StaleModelError("the generator package modelgen is not installed, so the "
                              "generated model cannot be checked against it")
    return Path(spec.origin).resolve().parent


GENERATOR_RUNTIME_MODULES = ("build.py", "inertial.py", "identifiability.py")
"""The runtime modules whose code shapes what the generator writes (parameter values,
base-parameter sets): part of the generator for staleness."""


def generator_sha256() -> str:
    """Hash of the generator's sources: a changed generator makes every model stale."""
    root = generator_dir()
    here = Path(__file__).resolve().parent
    sources = [(p.relative_to(root).as_posix(), p) for p in sorted(root.rglob("*.py"))]
    sources += [(f"coopctl/{name}", here / name) for name in GENERATOR_RUNTIME_MODULES]
    digest = hashlib.sha256()
    for name, path in sources:
        digest.update(name.encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def resolve_robot_file(recorded: str) -> Path:
    path = Path(recorded)
    return path if path.is_absolute() else PROJECT_DIR / path


def check_manifest(directory: Path, robot_file: Path | None = None) -> str | None:
    """None when ``directory`` holds a current model (of ``robot_file``, if given), else what
    is out of date."""
    manifest_path = directory / "manifest.json"
    if not manifest_path.exists():
        return f"no manifest.json in {directory}"
    try:
        manifest = json.loads(manifest_path.read_text())
    except (OSError, ValueError) as error:
        return f"unreadable {manifest_path}: {error}"
    recorded = resolve_robot_file(manifest.get("robot_file", ""))
    source = robot_file if robot_file is not None else recorded
    if robot_file is not None and source.resolve() != recorded.resolve():
        return f"generated from {recorded}, not from {source}"
    if not source.exists():
        return f"the robot file {source} named by {manifest_path} does not exist"
    if _sha256(source) != manifest.get("robot_file_sha256"):
        return f"the robot file {source} changed since the model was generated"
    if generator_sha256() != manifest.get("generator_sha256"):
        return ("the generator (modelgen/ and the coopctl modules it uses: "
                f"{', '.join(GENERATOR_RUNTIME_MODULES)}) "
                "changed since the model was generated")
    for name, digest in manifest.get("sources", {}).items():
        path = directory / name
        if not path.exists():
            return f"{path} is missing"
        if _sha256(path) != digest:
            return f"{path} was modified after generation"
    return None


def load_manifest(directory: Path) -> dict:
    """The manifest of a current model, or :class:`StaleModelError` saying what to run."""
    problem = check_manifest(directory)
    if problem is not None:
        raise StaleModelError(f"generated model {directory} is stale or incomplete: {problem}; "
                              f"{REGENERATE}")
    return json.loads((directory / "manifest.json").read_text())
