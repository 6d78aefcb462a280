"""Folders coopctl writes its results into: checked before any work, replaced atomically.

A results folder carries a marker file of its own, ``.coopctl-results``, written by coopctl,
which records the files coopctl put there (paths relative to it: an exported controller has
an ``example/`` folder). A folder may be (re)written only when it does not exist, is empty,
or carries the marker and holds nothing but the files it records and the folders holding
them (a folder or a link under a recorded file's name is the user's, and nothing recorded
is followed out of the folder): a user's folder, a user's file inside a results folder, a
file, the current folder, a path below a file and a name too long for its staging folder
are refused before the run starts, so a refusal never costs a simulation. The new content
is written into a staging folder beside the target and exchanged with it atomically
(:mod:`coopctl.model_format.staging`), so a reader never sees half a result and a kill at any
instant leaves the previous results or the new ones at the path; the previous folder is then
deleted file by file, coopctl's own files only. Every command that writes a results folder
first recovers what an earlier, killed write of it left behind.
"""
from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path, PurePosixPath

from coopctl.model_format.errors import InputError, notice
from coopctl.model_format.files import existing_ancestor, file_kind, write_atomically
from coopctl.model_format.input_file import read_json
from coopctl.model_format.staging import name_room, recover, replace_folder, stage_inside

MARKER = ".coopctl-results"


def _marker(path: Path) -> dict | None:
    """The marker of a folder coopctl wrote, or None."""
    if file_kind(Path(path) / MARKER) != "a file":
        return None
    try:
        marker = read_json(Path(path) / MARKER, "results marker")
    except InputError:
        return None
    if not (isinstance(marker, dict) and marker.get("written_by") == "coopctl"
            and isinstance(marker.get("files", []), list) and all(isinstance(f, str) for f in marker.get("files", []))):
        return None
    return marker


def _write_marker(folder: Path, kind: str, files: list[str]) -> None:
    write_atomically(folder / MARKER, (json.dumps({"written_by": "coopctl", "kind": kind,
                                                   "files": sorted(files)}) + "\n").encode())


def results_kind(path: Path) -> str | None:
    """What coopctl wrote ``path`` as (``run``, ``compare``, ``plants``, ``sweep``), or None
    when it is not a results folder."""
    marker = _marker(path)
    return None if marker is None else str(marker.get("kind"))


def is_results_folder(path: Path) -> bool:
    """Whether ``path`` is a folder coopctl wrote."""
    return _marker(path) is not None


def _files_below(folder: Path) -> list[str]:
    """The regular files below ``folder``, as paths relative to it (``example/main.c``)."""
    return sorted(path.relative_to(folder).as_posix() for path in Path(folder).rglob("*")
                  if path.is_file() and not path.is_symlink())


def _reached_plainly(folder: Path, name: str) -> bool:
    """Whether ``folder/name`` is a regular file inside ``folder`` reached through no link."""
    parts = PurePosixPath(name).parts
    if not parts or ".." in parts or PurePosixPath(name).is_absolute():
        return False
    path = Path(folder)
    for part in parts:
        path = path / part
        if path.is_symlink():
            return False
    return path.is_file()


def _own_files(folder: Path) -> list[str]:
    """The regular files of a results folder that its marker records as coopctl's (paths
    relative to it). coopctl writes only files and the folders that hold them, so a folder
    or a link under a recorded name is the user's, and so is anything below a link."""
    recorded = set((_marker(folder) or {}).get("files") or ())
    return sorted(name for name in recorded if name != MARKER and _reached_plainly(folder, name))


def _own_folders(own: list[str]) -> set[str]:
    """The folders that hold coopctl's files (relative paths), the folder itself excluded."""
    return {parent.as_posix() for name in own for parent in PurePosixPath(name).parents if parent.parts}


def foreign_entries(path: Path) -> list[str]:
    """What a results folder holds that is not coopctl's: every entry but the marker, its own
    files and the folders that hold them (all of it when the marker records none) — a
    folder of the user's is named, not what it holds."""
    own = set(_own_files(path))
    folders = _own_folders(sorted(own))
    found = []

    def visit(relative: str) -> None:
        for name in sorted(os.listdir(Path(path) / relative)):
            child = f"{relative}/{name}" if relative else name
            full = Path(path) / child
            if child in own or child == MARKER:
                continue
            if child in folders and full.is_dir() and not full.is_symlink():
                visit(child)
            else:
                found.append(child)

    visit("")
    return found


def _remove_own(folder: Path) -> None:
    """Delete the files of a results folder that coopctl recorded writing, its marker, and
    the folders once empty: file by file, so that whatever else it holds (put there after
    the check) stays, with a notice."""
    ours = is_results_folder(folder)
    own = _own_files(folder)
    for name in own:
        (folder / name).unlink(missing_ok=True)
    if ours:
        (folder / MARKER).unlink(missing_ok=True)
    for name in sorted(_own_folders(own), key=lambda n: -n.count("/")):
        try:
            (folder / name).rmdir()
        except OSError:
            pass                                  # it holds what coopctl did not write: the notice below
    try:
        folder.rmdir()
    except OSError:
        notice(f"{folder} kept: it holds files coopctl did not write")


class OutputFolder:
    """A results folder of one ``kind`` (``run``, ``compare``, ``sweep``) at ``path``;
    ``option`` names where the path came from in error messages (e.g. ``--out``)."""

    def __init__(self, path: str | Path, kind: str, option: str | None = "--out"):
        self.path = Path(os.path.abspath(Path(path).expanduser()))
        self.kind = kind
        self.option = option
        if self.path.parent.is_dir():
            recover(self.path, _remove_own)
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
        kind = "a link" if path.is_symlink() else file_kind(path)
        if kind not in (None, "a folder"):
            raise self._refuse(f"is {kind}, not a folder; coopctl never replaces a file with "
                               "its results: choose another path")
        if len(os.fsencode(path.name)) > name_room(existing_ancestor(path.parent)):
            raise self._refuse(f"its name is {len(os.fsencode(path.name))} bytes long; a results folder's "
                               f"name may be at most {name_room(existing_ancestor(path.parent))} bytes "
                               "(its staging folder's name adds to it)")
        if path.is_dir() and any(path.iterdir()):
            if not is_results_folder(path):
                raise self._refuse(f"exists and was not written by coopctl (it has no {MARKER} "
                                   "marker); coopctl never replaces a folder it did not write: "
                                   "choose another path, or delete or empty that folder yourself")
            foreign = foreign_entries(path)
            if foreign:
                raise self._refuse(f"holds files coopctl did not write ({', '.join(foreign[:5])}"
                                   f"{', …' if len(foreign) > 5 else ''}); coopctl never deletes "
                                   "them: move them out, or choose another path")
        ancestor = existing_ancestor(path.parent)
        if not ancestor.is_dir():
            raise self._refuse(f"lies below {ancestor}, which is a file, not a folder")
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise self._refuse(f"cannot be created: {ancestor} is not writable")

    def write(self, writer: Callable[[Path], None]) -> Path:
        """Run ``writer(folder)`` on a new staging folder beside the target, then put it in
        place of the target atomically (whose earlier content, if any, was coopctl's)."""
        def write(new: Path) -> None:
            writer(new)
            _write_marker(new, self.kind, _files_below(new))
            self.check()                          # it may have changed while we wrote

        return replace_folder(self.path, write, _remove_own)

    def update(self, writer: Callable[[Path], None]) -> list[Path]:
        """Add or replace files of an existing results folder: ``writer(folder)`` writes
        them into a staging folder inside it, then each is renamed into place (a file there
        that coopctl did not write is never replaced)."""
        marker = _marker(self.path)
        if marker is None:
            raise self._refuse(f"is not a results folder written by coopctl (no {MARKER} marker)")
        with stage_inside(self.path) as staging:
            writer(staging)
            items = sorted(item for item in staging.iterdir() if item.is_file())
            foreign = set(foreign_entries(self.path))
            taken = [item.name for item in items if item.name in foreign]
            if taken:
                raise self._refuse(f"holds files coopctl did not write ({', '.join(taken)}); "
                                   "coopctl never replaces them: move them out first")
            _write_marker(self.path, marker.get("kind", ""), [*marker.get("files", []),
                                                             *(item.name for item in items)])
            placed = []
            for item in items:
                os.replace(item, self.path / item.name)
                placed.append(self.path / item.name)
            return placed
