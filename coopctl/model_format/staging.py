"""Replacing a whole folder so that no kill, at any instant, loses it — and recovering the
folders a killed write leaves behind.

A folder ``DIR/NAME`` is written through a *staging folder* beside it,
``DIR/.NAME.coopctl-<pid>-<start>-<random>``, that proves whose it is: its ``owner.json``
records that coopctl made it, for which target, on which host and boot, and by which process
(pid and start time, so that a reused pid is not taken for it). The new content is written
into its ``new/``; ``owner.json`` is then marked complete, and ``new/`` and ``NAME`` are
exchanged in one system call (Linux ``renameat2(RENAME_EXCHANGE)``): at every instant ``NAME``
is either the previous content or the new one, whole. ``new/`` then holds the previous content;
it is deleted as its ``remove`` callback says (only what the content's own marker records as
written by coopctl), then ``owner.json`` and the staging folder. A new target is simply
renamed into place.

Where the exchange is not available (not Linux, or a file system without it), ``NAME`` is
first renamed to the staging folder's ``previous/`` and ``new/`` then renamed to ``NAME``: a
kill between the two renames leaves ``NAME`` missing for a moment, and :func:`recover` puts
the complete new content in its place.

:func:`recover`, run before any write of ``NAME`` (every command that writes a folder runs it
first), looks at the staging folders of ``NAME`` (beside it, and those :func:`stage_inside`
makes inside it) whose ``owner.json`` is coopctl's, names ``NAME``, and was made on this host
by a process that is gone: a missing ``NAME`` gets the complete ``new/`` (or else the
``previous/``) back; every other part is deleted — ``new/`` whole while it was still being
written (all of it is the dead process's), otherwise through ``remove``. It says what it did
in one line. A staging folder of a live process, or of another host, is left alone.
"""
from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import socket
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from coopctl.model_format.errors import notice
from coopctl.model_format.files import write_atomically

OWNER = "owner.json"
NEW, PREVIOUS = "new", "previous"
TAG = ".coopctl-"
"""Staging folders are named ``.<target>.coopctl-<owner token>-<random>`` beside their target,
``.coopctl-<owner token>-<random>`` inside it."""
STAGING_NAME_EXTRA = len(".") + len(".coopctl-") + 8 + 1 + 20 + 1 + 8
"""Bytes a staging folder's name adds to its target's: a pid of ≤ 8 digits, a start time of
≤ 20, the random part of 8; a target name must leave room for them (:func:`name_room`)."""
Remove = Callable[[Path], None]


def _process_start(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks after boot, Linux), 0 where the system does
    not say, None when there is no such process."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            return int(stat.read().rsplit(b")", 1)[1].split()[19])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, IndexError):
        pass
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass
    return 0


def _boot_id() -> str:
    """This boot of this machine (Linux), or '' where the system does not say."""
    try:
        with open("/proc/sys/kernel/random/boot_id", encoding="ascii") as boot:
            return boot.read().strip()
    except OSError:
        return ""


def _me() -> dict:
    pid = os.getpid()
    return {"written_by": "coopctl", "pid": pid, "process_start": _process_start(pid) or 0,
            "host": socket.gethostname(), "boot_id": _boot_id()}


def _owner(staging: Path) -> dict | None:
    """The owner record of a staging folder coopctl made, or None."""
    try:
        owner = json.loads((staging / OWNER).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not (isinstance(owner, dict) and owner.get("written_by") == "coopctl"
            and isinstance(owner.get("pid"), int) and isinstance(owner.get("process_start"), int)
            and isinstance(owner.get("target"), str)):
        return None
    return owner


def _gone(owner: dict) -> bool:
    """Whether the process that made a staging folder has ended (a process of another host
    cannot be told: it is not)."""
    if owner.get("host") != socket.gethostname():
        return False
    if owner.get("boot_id") and _boot_id() and owner["boot_id"] != _boot_id():
        return True                                        # the machine rebooted since
    start = _process_start(owner["pid"])
    return start is None or (start != 0 and owner["process_start"] != 0 and start != owner["process_start"])


def process_token() -> str:
    """This process as ``<pid>-<start>``, for the names of what it writes temporarily."""
    owner = _me()
    return f"{owner['pid']}-{owner['process_start']}"


def token_gone(token: str) -> bool:
    """Whether the process a :func:`process_token` names (on this host) has ended; False for
    anything else."""
    pid, _, start = token.partition("-")
    if not (pid.isdigit() and start.isdigit()):
        return False
    return _gone({"host": socket.gethostname(), "pid": int(pid), "process_start": int(start)})


def name_room(parent: Path) -> int:
    """The longest name (bytes) a folder in ``parent`` may have so that its staging folder's
    name still fits the file system's limit."""
    try:
        limit = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    return limit - STAGING_NAME_EXTRA


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` atomically (Linux renameat2 RENAME_EXCHANGE); False where the
    system or the file system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except AttributeError:                                  # a C library before glibc 2.28
        return False
    at_fdcwd, rename_exchange = -100, 2
    renameat2.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _make(parent: Path, prefix: str, target: str) -> Path:
    owner = {**_me(), "target": target, "complete": False}
    staging = Path(tempfile.mkdtemp(prefix=f"{prefix}{process_token()}-", dir=parent))
    write_atomically(staging / OWNER, (json.dumps(owner) + "\n").encode())
    return staging


def _mark_complete(staging: Path) -> None:
    owner = _owner(staging)
    write_atomically(staging / OWNER, (json.dumps({**owner, "complete": True}) + "\n").encode())


def _discard(staging: Path) -> None:
    """Delete a staging folder whose parts are gone (or hold only empty folders, left by a
    deletion that was itself interrupted): its owner record, then itself."""
    for part in (staging / NEW, staging / PREVIOUS):
        if part.is_dir() and not part.is_symlink() and not any(p.is_file() or p.is_symlink() for p in part.rglob("*")):
            shutil.rmtree(part)
    (staging / OWNER).unlink(missing_ok=True)
    try:
        staging.rmdir()
    except OSError:
        notice(f"{staging} kept: it holds files coopctl did not write")


def replace_folder(target: Path, write: Callable[[Path], None], remove: Remove) -> Path:
    """Write a new content of the folder ``target`` with ``write(folder)`` into a staging
    folder and put it in place of ``target`` atomically (see the module docstring);
    ``remove(folder)`` deletes a previous content that was coopctl's."""
    target = Path(target)
    parent = target.parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = _make(parent, f".{target.name}{TAG}", target.name)
    new, previous = staging / NEW, staging / PREVIOUS
    complete = False
    try:
        new.mkdir()
        write(new)
        os.chmod(new, 0o755)
        _mark_complete(staging)
        complete = True
        if not target.exists():
            os.rename(new, target)
        elif _exchange(new, target):
            remove(new)                                   # the previous content
        else:
            os.rename(target, previous)
            try:
                os.rename(new, target)
            except BaseException:
                os.rename(previous, target)
                raise
            remove(previous)
    finally:
        if new.exists():
            remove(new) if complete else shutil.rmtree(new)   # unfinished: made by this call, all ours
        _discard(staging)
    return target


@contextmanager
def stage_inside(folder: Path) -> Iterator[Path]:
    """A staging folder inside ``folder`` for files to be moved into it one by one (all of
    it this process's, deleted at the end, or by :func:`recover` once its process is gone)."""
    staging = _make(folder, TAG, folder.name)
    try:
        (staging / NEW).mkdir()
        yield staging / NEW
    finally:
        shutil.rmtree(staging / NEW)
        _discard(staging)


def _unowned_and_empty(path: Path, prefix: str) -> bool:
    """A staging folder killed before its owner record was written: empty but for that
    record's temporary file, of a process (named by the folder's name) that is gone."""
    pid, _, rest = path.name[len(prefix):].partition("-")
    if any(not n.startswith(f".{OWNER}.") for n in os.listdir(path)):
        return False
    return token_gone(f"{pid}-{rest.partition('-')[0]}")


def _stranded(folder: Path, prefix: str, target: str) -> list[Path]:
    """The staging folders of ``target`` in ``folder`` whose process is gone (see the module
    docstring); those killed before their owner record are deleted here, being empty."""
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return []
    found = []
    for name in names:
        path = folder / name
        if not (name.startswith(prefix) and path.is_dir() and not path.is_symlink()):
            continue
        owner = _owner(path)
        if owner is not None and owner["target"] == target and _gone(owner):
            found.append(path)
        elif owner is None and _unowned_and_empty(path, prefix):
            shutil.rmtree(path)
    return found


def recover(target: Path, remove: Remove) -> list[str]:
    """Recover or delete the stranded staging folders of ``target`` (see the module
    docstring); returns what was done, one line each, and says it as a notice."""
    target = Path(target)
    done = []
    for staging in _stranded(target.parent, f".{target.name}{TAG}", target.name):
        owner = _owner(staging)
        new, previous = staging / NEW, staging / PREVIOUS
        action = "removed its staging folder"
        if not target.exists() and new.is_dir() and owner.get("complete"):
            os.rename(new, target)
            action = "put its complete new content in place"
        elif not target.exists() and previous.is_dir():
            os.rename(previous, target)
            action = "put the previous content back"
        if new.is_dir() and not owner.get("complete"):
            shutil.rmtree(new)                            # unfinished: all of it the dead process's
        for part in (new, previous):
            if part.is_dir() and not part.is_symlink():
                remove(part)
        _discard(staging)
        done.append(f"recovered an interrupted write of {target} (process {owner['pid']} is gone): {action}")
    if target.is_dir() and not target.is_symlink():
        for staging in _stranded(target, TAG, target.name):
            pid = _owner(staging)["pid"]
            shutil.rmtree(staging / NEW, ignore_errors=True)
            _discard(staging)
            done.append(f"recovered an interrupted update of {target} (process {pid} is gone): "
                        "removed its staging folder")
    for line in done:
        notice(line)
    return done
