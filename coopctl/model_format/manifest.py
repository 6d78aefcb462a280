"""A generated model's ``manifest.json``: its schema, and the checks by content hash.

modelgen writes the manifest beside the files it generates; it records, among the model's
definitions, the SHA-256 of the robot file it was generated from, of the generator's own
sources, and of every generated file. Two checks use it:

- :func:`check_files` (the runtime's): every generated file hashes to what the manifest
  recorded, and, when the robot file is known (a scenario names it), so does the robot file.
  Nothing else — the runtime needs neither the generator nor its sources.
- the generator's own check (``python -m modelgen generate``) adds its sources' hash: a
  changed generator makes every model stale, and regenerating is its job.

The manifest records its own hash too (:func:`manifest_digest`), so that modelgen knows a
folder it may regenerate (:func:`written_by_modelgen`) from one that merely holds a file of
that name.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

from coopctl.model_format.errors import InputError, StaleModelError
from coopctl.model_format.files import file_kind
from coopctl.model_format.input_file import read_json

MANIFEST = "manifest.json"
MANIFEST_VERSION = 2
"""2: the robot file is recorded by name and hash only (models move with their folders)."""
REGENERATE = "run `python -m modelgen generate ROBOT.toml` (`make generate` for the paper robot)"


def kernels_stem(robot: str) -> str:
    """The name, without suffix, of a model's generated C and serialized functions."""
    return f"{robot}_kernels"


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def manifest_digest(manifest: dict) -> str:
    """The SHA-256 of a manifest's content, its own ``manifest_sha256`` left out (keys sorted,
    so that the layout of the file does not matter)."""
    content = {key: value for key, value in manifest.items() if key != "manifest_sha256"}
    return hashlib.sha256(json.dumps(content, sort_keys=True, ensure_ascii=False).encode()).hexdigest()


def written_by_modelgen(directory: Path, manifest: object) -> bool:
    """Whether ``manifest`` (read from ``directory``) proves that modelgen wrote the folder: it
    hashes to its own ``manifest_sha256`` — or, written before manifests recorded that, every
    file it records is there as it recorded it."""
    if not isinstance(manifest, dict) or manifest.get("manifest_version") != MANIFEST_VERSION:
        return False
    if "manifest_sha256" in manifest:
        return manifest["manifest_sha256"] == manifest_digest(manifest)
    sources = manifest.get("sources")
    return (isinstance(sources, dict) and bool(sources)
            and all(isinstance(name, str) and "/" not in name and (Path(directory) / name).is_file()
                    and sha256(Path(directory) / name) == digest for name, digest in sources.items()))


def read_manifest(directory: Path) -> dict:
    """The manifest of ``directory``, or :class:`StaleModelError` saying why there is none."""
    path = Path(directory) / MANIFEST
    try:
        manifest = read_json(path, "model manifest")
    except InputError as error:
        if file_kind(path) is None:
            raise StaleModelError(f"no {MANIFEST} in {directory}; {REGENERATE}") from None
        raise StaleModelError(f"unreadable {path} ({error.reason}); {REGENERATE}") from None
    if not isinstance(manifest, dict) or manifest.get("manifest_version") != MANIFEST_VERSION:
        raise StaleModelError(f"{path} is not a version-{MANIFEST_VERSION} model manifest; {REGENERATE}")
    sources = manifest.get("sources")
    if not (isinstance(sources, dict) and all(isinstance(name, str) and isinstance(digest, str)
                                              and name == Path(name).name and name not in ("", ".", "..")
                                              for name, digest in sources.items())):
        raise StaleModelError(f"{path}: its sources are not the file names and hashes of a model; {REGENERATE}")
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
