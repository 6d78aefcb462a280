"""Folders coopctl writes its results into: checked before any work, replaced atomically.

A results folder carries a marker file of its own, ``.coopctl-results``, written by coopctl.
A folder may be (re)written only when it does not exist, is empty, or carries the marker:
a user's folder, a file, the current folder or a path below a file is refused before the
run starts, so a refusal never costs a simulation. The new content is written into a
hidden temporary folder beside the target and renamed into place, so a reader never sees
half a result, an interrupted write leaves the previous result as it was, and nothing is
left behind.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from coopctl.model_format.errors import InputError
from coopctl.model_format.files import existing_ancestor

MARKER = ".coopctl-results"


def is_results_folder(path: Path, kinds: tuple[str, ...] | None = None) -> bool:
    """Whether ``path`` is a folder coopctl wrote (of one of ``kinds``, if given)."""
    try:
        marker = json.loads((Path(path) / MARKER).read_text())
    except (OSError, ValueError):
        return False
    return (isinstance(marker, dict) and marker.get("written_by") == "coopctl"
            and (kinds is None or marker.get("kind") in kinds))


def _remove_own(folder: Path) -> None:
    """Delete a folder only if coopctl wrote it (marker) or it is empty."""
    if is_results_folder(folder):
        shutil.rmtree(folder)
    elif folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()


class OutputFolder:
    """A results folder of one ``kind`` (``run``, ``compare``, ``sweep``) at ``path``;
    ``option`` names where the path came from in error messages (e.g. ``--out``)."""

    def __init__(self, path: str | Path, kind: str, option: str | None = "--out"):
        self.path = Path(os.path.abspath(Path(path).expanduser()))
        self.kind = kind
        self.option = option
        self.check()

    def _refuse(self, reason: str) -> InputError:
        return InputError(f"option {self.option}" if self.option else None, None,
                          f"{self.path}: {reason}")

    def check(self) -> None:
        """Refuse a target coopctl may not write (see the module docstring)."""
        path = self.path
        if path.parent == path:
            raise self._refuse("is the root of the file system; choose a folder of its own")
        cwd = Path.cwd().resolve()
        if path.resolve() == cwd or path.resolve() in cwd.parents:
            raise self._refuse("is the current folder or contains it; choose a new folder")
        if path.is_symlink() or (path.exists() and not path.is_dir()):
            raise self._refuse("is a file, not a folder; coopctl never replaces a file with "
                               "its results: choose another path")
        if path.is_dir() and any(path.iterdir()) and not is_results_folder(path):
            raise self._refuse(f"exists and was not written by coopctl (it has no {MARKER} "
                               "marker); coopctl never replaces a folder it did not write: "
                               "choose another path, or delete or empty that folder yourself")
        ancestor = existing_ancestor(path.parent)
        if not ancestor.is_dir():
            raise self._refuse(f"lies below {ancestor}, which is a file, not a folder")
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise self._refuse(f"cannot be created: {ancestor} is not writable")

    def write(self, writer: Callable[[Path], None]) -> Path:
        """Run ``writer(folder)`` on a new hidden folder beside the target, then put it in
        place of the target (whose earlier content, if any, was coopctl's)."""
        path = self.path
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.coopctl-new-", dir=path.parent))
        old = None
        try:
            (tmp / MARKER).write_text(json.dumps({"written_by": "coopctl", "kind": self.kind}) + "\n")
            writer(tmp)
            os.chmod(tmp, 0o755)
            self.check()                          # it may have changed while we wrote
            if path.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}.coopctl-old-", dir=path.parent))
                os.rename(path, old / "previous")
                try:
                    os.rename(tmp, path)
                except BaseException:
                    os.rename(old / "previous", path)
                    raise
            else:
                os.rename(tmp, path)
        finally:
            if tmp.exists():
                _remove_own(tmp)
            if old is not None:
                if (old / "previous").exists():
                    _remove_own(old / "previous")
                _remove_own(old)
        return path

    def update(self, writer: Callable[[Path], None]) -> list[Path]:
        """Add or replace files of an existing results folder: ``writer(folder)`` writes
        them into a hidden folder inside it, then each is renamed into place."""
        if not is_results_folder(self.path):
            raise self._refuse(f"is not a results folder written by coopctl (no {MARKER} marker)")
        staging = Path(tempfile.mkdtemp(prefix=".coopctl-new-", dir=self.path))
        try:
            (staging / MARKER).write_text(json.dumps({"written_by": "coopctl", "kind": "staging"}) + "\n")
            writer(staging)
            placed = []
            for item in sorted(staging.iterdir()):
                if item.name != MARKER and item.is_file():
                    os.replace(item, self.path / item.name)
                    placed.append(self.path / item.name)
            return placed
        finally:
            _remove_own(staging)
