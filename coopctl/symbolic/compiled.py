"""Generate C for CasADi functions built at run time, compile once, load, cache.

The closed loop and the controller depend on a scenario's structure (number of robots,
grasps, coupled base set, κ setting), so they are generated when a scenario is set up.
The C lands in the user cache (:func:`~coopctl.model_format.build.cache_dir`, folder
``closed_loops``) under a hash of its own text; the library beside it is built only when
missing, so a second run of the same structure costs no compilation. Building the CasADi
expressions and generating their C costs a few hundred milliseconds too, so
:func:`compile_for_key` also files the C's folder under a key of everything the code is a
function of (the runtime's sources, the models, the structure): a later run with the same
key loads the library without building anything. The C found that way is still checked
against the hash it is named by, and its library against the hash recorded when it was built.
"""
from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path

import casadi as ca

from coopctl.model_format.build import cache_dir, generate_c, load_functions
from coopctl.model_format.errors import InputError, notice
from coopctl.model_format.files import file_kind, write_atomically
from coopctl.model_format.input_file import read_bytes, read_json

MAX_SOURCE_BYTES = 2**30
"""The largest generated C a cache entry may point to (the largest closed loop is tens of MB)."""
# Large generated functions: -O1 compiles 25–40 % faster than -O2 and runs within 5 %.
LOOP_FLAGS = ("-O1", "-fPIC", "-shared", "-fno-semantic-interposition")


class CompiledFunctions(dict):
    """name → compiled ``casadi.external`` function; ``library`` is the shared object,
    ``source`` the generated C it was built from."""

    def __init__(self, functions: dict[str, ca.Function], library: Path, source: Path):
        super().__init__(functions)
        self.library = library
        self.source = source


def compile_functions(stem: str, functions: Sequence[ca.Function],
                      flags: tuple[str, ...] = LOOP_FLAGS) -> CompiledFunctions:
    """Compiled (``casadi.external``) versions of ``functions``, by name."""
    source_text = generate_c(stem, functions)
    folder = cache_dir() / "closed_loops" / f"{stem}-{_digest(source_text)}"
    folder.mkdir(parents=True, exist_ok=True)
    source = folder / f"{stem}.c"
    if not source.exists() or source.read_bytes() != source_text:
        if source.exists():
            notice(f"{source} differs from the code it is named by; rewriting it")
        write_atomically(source, source_text)
    compiled, library = load_functions(source, [f.name() for f in functions], flags, folder)
    return CompiledFunctions(compiled, library, source)


def _digest(source_text: bytes) -> str:
    """What a closed loop's folder is named by: 16 hex digits of the SHA-256 of its C."""
    return hashlib.sha256(source_text).hexdigest()[:16]


CODE_GENERATING = ("model_format", "symbolic", "model", "dynamics", "control", "sim/closed_loop.py", "sim/held_loop.py",
                   "sim/robot_functions.py")
"""The parts of coopctl whose code builds the run-time functions (folders, or files of
``sim``): only they key the cache, so editing the CLI, a study or a figure recompiles nothing."""


def code_generating_sources() -> list[Path]:
    """The source files of :data:`CODE_GENERATING`, sorted."""
    root = Path(__file__).resolve().parent.parent
    parts = [root / part for part in CODE_GENERATING]
    return sorted(path for part in parts for path in ([part] if part.is_file() else part.rglob("*.py")))


@lru_cache(maxsize=1)
def runtime_sha256() -> str:
    """Hash of the sources that build the run-time functions (:func:`code_generating_sources`)
    and of casadi's version."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256(ca.__version__.encode())
    for path in code_generating_sources():
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def compile_for_key(stem: str, key: object, names: Sequence[str],
                    build: Callable[[], Sequence[ca.Function]],
                    flags: tuple[str, ...] = LOOP_FLAGS) -> CompiledFunctions:
    """The functions ``names`` compiled from ``build()`` — or, when code for ``key`` (any
    JSON-able description of what ``build`` depends on besides the runtime's sources) was
    generated before and is intact, loaded without calling ``build``."""
    text = json.dumps([stem, runtime_sha256(), key, list(names), list(flags)], sort_keys=True)
    entry = cache_dir() / "closed_loops" / "index" / f"{hashlib.sha256(text.encode()).hexdigest()[:32]}.json"
    folder = _indexed_folder(entry, stem)
    if folder is not None:
        source = folder / f"{stem}.c"
        try:
            if _digest(read_bytes(source, "generated closed loop", MAX_SOURCE_BYTES)) == folder.name.rsplit("-", 1)[1]:
                compiled, library = load_functions(source, names, flags, folder)
                return CompiledFunctions(compiled, library, source)
        except InputError:
            pass                              # not intact: build it
    compiled = compile_functions(stem, build(), flags)
    entry.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(entry, json.dumps({"folder": compiled.library.parent.name}).encode())
    return compiled


def _indexed_folder(entry: Path, stem: str) -> Path | None:
    """The folder of closed loops an index entry names — a JSON object whose ``folder`` is the
    name ``<stem>-<16 hex digits>`` of a folder beside the index — or None (no entry, or one
    that is not such an object: it is rewritten)."""
    if file_kind(entry) is None:
        return None
    try:
        record = read_json(entry, "cache index entry", 4096)
    except InputError as error:
        notice(f"{error}; rebuilding it")
        return None
    name = record.get("folder") if isinstance(record, dict) else None
    if not (isinstance(name, str) and re.fullmatch(re.escape(stem) + r"-[0-9a-f]{16}", name)):
        notice(f"{entry}: not a cache index entry (expected {{\"folder\": \"{stem}-<hash>\"}}); rebuilding it")
        return None
    return entry.parent.parent / name


def executed_instructions(f: ca.Function) -> int:
    """The operations one call of the SX function ``f`` executes: its instructions other
    than reading inputs and writing outputs (which cost nothing where a caller passes its
    own arrays), with each call of another function counted as that function's operations.
    (``n_instructions`` counts a call as one instruction, and every input element read.)"""
    io = (ca.OP_INPUT, ca.OP_OUTPUT)
    total = 0
    calls = f.instructions_sx()
    for k in range(f.n_instructions()):
        operation = f.instruction_id(k)
        if operation == ca.OP_CALL:
            callee = calls[k].which_function()
            total += executed_instructions(callee) if callee.is_a("SXFunction") else callee.n_instructions()
        elif operation not in io:
            total += 1
    return total
