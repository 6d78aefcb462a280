"""Compile generated C into a shared library with the system C compiler (PERF-NOTES).

The library's file name carries a hash of its source and of the flags, so a library is
never stale: a changed source or flag set is a different file, built on first use. The
build writes to a temporary file and renames it into place, so concurrent builds and
interrupted ones leave no half-written library behind.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from coopctl.errors import CoopctlError

COMPILER = os.environ.get("CC", "gcc")
# -fno-semantic-interposition lets gcc inline CasADi's small helpers (casadi_sq, …) inside
# a shared object: 10–17 % faster, bit-identical (PERF-NOTES). -O1 and -O2 run within 5 %
# of each other; kernels are small, so -O2; large closed-loop functions pass -O1.
KERNEL_FLAGS = ("-O2", "-fPIC", "-shared", "-fno-semantic-interposition")


class BuildError(CoopctlError):
    """The C compiler is missing or refused the generated code."""


def generate_c(stem: str, functions: Sequence[ca.Function]) -> bytes:
    """The C of ``functions`` (one ``casadi.CodeGenerator``, file ``<stem>.c``) as bytes."""
    with tempfile.TemporaryDirectory() as tmp:
        generator = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for f in functions:
            generator.add(f)
        generator.generate(tmp + os.sep)
        return Path(tmp, f"{stem}.c").read_bytes()


def write_atomically(path: Path, data: bytes, mode: int = 0o644) -> None:
    """Write through a temporary file in the same folder and rename it into place."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)
    os.chmod(tmp, mode)
    os.replace(tmp, path)


def library_path(source: Path, flags: tuple[str, ...], build_dir: Path | None = None) -> Path:
    """Where the library of ``source`` built with ``flags`` lives (content-addressed)."""
    digest = hashlib.sha256(source.read_bytes() + "\0".join((COMPILER, *flags)).encode())
    return (build_dir or source.parent) / f"{source.stem}.{digest.hexdigest()[:16]}.so"


def compile_library(source: Path, flags: tuple[str, ...] = KERNEL_FLAGS,
                    build_dir: Path | None = None) -> Path:
    """Build ``source`` into its shared library unless that library exists already."""
    target = library_path(source, flags, build_dir)
    if target.exists():
        return target
    if shutil.which(COMPILER) is None:
        raise BuildError(f"C compiler {COMPILER!r} not found: install gcc (or set CC) "
                         f"to build {source}")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    os.close(fd)
    try:
        result = subprocess.run([COMPILER, *flags, "-o", partial, str(source), "-lm"],
                                capture_output=True, text=True)
        if result.returncode != 0:
            raise BuildError(f"{COMPILER} failed on {source}:\n{result.stderr.strip()[:2000]}")
        os.chmod(partial, 0o755)
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    return target


def compiler_version() -> str:
    try:
        out = subprocess.run([COMPILER, "--version"], capture_output=True, text=True)
    except OSError:
        return "unavailable"
    return out.stdout.splitlines()[0] if out.stdout else "unknown"
