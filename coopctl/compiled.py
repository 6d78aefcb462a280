"""Generate C for CasADi functions built at run time, compile once, load, cache.

The closed loop and the controller depend on a scenario's structure (number of robots,
grasps, coupled base set, κ setting), so they are generated when a scenario is set up.
The C lands in the user cache (:func:`~coopctl.model_format.build.cache_dir`, folder
``closed_loops``) under a hash of its own text; the library beside it is built only when
missing, so a second run of the same structure costs no compilation.
"""
from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from coopctl.model_format.build import cache_dir, generate_c, load_functions, write_atomically
from coopctl.model_format.errors import notice

# Large generated functions: -O1 compiles 25–40 % faster than -O2 and runs within 5 %.
LOOP_FLAGS = ("-O1", "-fPIC", "-shared", "-fno-semantic-interposition")


class CompiledFunctions(dict):
    """name → compiled ``casadi.external`` function; ``library`` is the shared object."""

    def __init__(self, functions: dict[str, ca.Function], library: Path):
        super().__init__(functions)
        self.library = library


def compile_functions(stem: str, functions: Sequence[ca.Function],
                      flags: tuple[str, ...] = LOOP_FLAGS) -> CompiledFunctions:
    """Compiled (``casadi.external``) versions of ``functions``, by name."""
    source_text = generate_c(stem, functions)
    digest = hashlib.sha256(source_text).hexdigest()[:16]
    folder = cache_dir() / "closed_loops" / f"{stem}-{digest}"
    folder.mkdir(parents=True, exist_ok=True)
    source = folder / f"{stem}.c"
    if not source.exists() or source.read_bytes() != source_text:
        if source.exists():
            notice(f"{source} differs from the code it is named by; rewriting it")
        write_atomically(source, source_text)
    compiled, library = load_functions(source, [f.name() for f in functions], flags, folder)
    return CompiledFunctions(compiled, library)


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
