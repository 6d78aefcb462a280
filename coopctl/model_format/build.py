"""Compile generated C into shared libraries in the user's cache, verify them, load them.

Libraries live in the cache folder (:func:`cache_dir`: ``COOPCTL_CACHE``, else the
platform's user cache, e.g. ``~/.cache/coopctl``), never beside the package. A library's
file name carries a hash of its source and of the compiler and flags, so a library is
never stale: a changed source or flag set is a different file, built on first use. The
build writes to a temporary file and renames it into place, so concurrent builds and
interrupted ones leave no half-written library behind, and it records the SHA-256 of the
library beside it: a cached library is used only when its bytes still hash to that.
"""
from __future__ import annotations

import ctypes
import glob
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from coopctl.model_format.errors import LOGGER, CoopctlError, notice
from coopctl.model_format.files import file_kind, write_atomically
from coopctl.model_format.interrupt import STOP_SIGNALS, Interrupted, signals_interrupt
from coopctl.model_format.staging import process_token, token_gone
from coopctl.model_format.manifest import sha256
from coopctl.model_format.memory import USABLE, available_memory, resident_memory

COMPILER = os.environ.get("CC", "gcc")
# -fno-semantic-interposition lets gcc inline CasADi's small helpers (casadi_sq, …) inside
# a shared object: 10–17 % faster, bit-identical. -O1 and -O2 run within 5 % of each
# other; kernels are small, so -O2; large closed-loop functions pass -O1.
KERNEL_FLAGS = ("-O2", "-fPIC", "-shared", "-fno-semantic-interposition")


COMPILE_MEMORY = {"-O2": (46 << 20, 212), "-O1": (47 << 20, 200)}
"""gcc's peak memory (its whole process tree: the driver, ``cc1``, ``as``, the linker) compiling
generated C with these flags, as (bytes, bytes per byte of C): CasADi's C is long lists of
expressions, which cc1 holds per function. Measured (gcc 12, sampled every 5 ms): the committed
models' kernels at -O2 — paper and tall 0.19 MB of C: 83 MiB, ur5_base 0.82 MB: 198 MiB,
so101_base 1.31 MB: 303 MiB, tiago 1.49 MB: 345 MiB (estimates 1.00–1.07× these); closed loops
at -O1 — paper 0.22 MB: 88 MiB, ur5_base 2.06 MB: 436 MiB, tiago 2.81 MB: 445 MiB (1.01–1.31×:
cc1's garbage collector makes its peak a sawtooth over what it holds, not a line in the C's
length; the line is drawn above every point, so that the check never lets a compile through
that does not fit)."""


class BuildError(CoopctlError):
    """The C compiler is missing or refused the generated code, or would not fit in memory."""


def compile_memory(source: Path, flags: tuple[str, ...]) -> int:
    """Bytes gcc takes at its peak compiling ``source`` with ``flags`` (:data:`COMPILE_MEMORY`,
    by the optimisation level; the highest for another)."""
    size = source.stat().st_size
    levels = [flag for flag in flags if flag in COMPILE_MEMORY] or list(COMPILE_MEMORY)
    return max(COMPILE_MEMORY[level][0] + COMPILE_MEMORY[level][1] * size for level in levels)


def check_compile_memory(source: Path, flags: tuple[str, ...]) -> None:
    """Refuse to start gcc when its peak (:func:`compile_memory`) would not fit in
    :data:`~coopctl.model_format.memory.USABLE` of the memory available: the check before a
    run covers a cold compile's peak too (this process keeps what it holds meanwhile)."""
    need, budget = compile_memory(source, flags), int(USABLE * available_memory())
    LOGGER.debug("memory: compiling %s adds up to %.4g MiB to the %.4g MiB the process holds (peak %.4g MiB)",
                 source.name, need / 2**20, resident_memory() / 2**20, (need + resident_memory()) / 2**20)
    if need > budget:
        raise BuildError(f"compiling {source} ({source.stat().st_size / 1e6:.3g} MB of C) takes ≈ "
                         f"{need / 2**30:.3g} GiB at gcc's peak, more than {USABLE:.0%} of the memory "
                         f"available ({budget / USABLE / 2**30:.3g} GiB): free memory, or compile it on "
                         "a larger machine (the library is then kept in the cache)")


def cache_dir() -> Path:
    """Where compiled libraries are kept: ``COOPCTL_CACHE``, else the user cache folder."""
    configured = os.environ.get("COOPCTL_CACHE")
    if configured:
        return Path(configured).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("coopctl", appauthor=False))


def generate_c(stem: str, functions: Sequence[ca.Function]) -> bytes:
    """The C of ``functions`` (one ``casadi.CodeGenerator``, file ``<stem>.c``) as bytes."""
    with tempfile.TemporaryDirectory() as tmp:
        generator = ca.CodeGenerator(f"{stem}.c", {"with_header": False})
        for f in functions:
            generator.add(f)
        generator.generate(tmp + os.sep)
        return Path(tmp, f"{stem}.c").read_bytes()


def library_path(source: Path, flags: tuple[str, ...], build_dir: Path | None = None) -> Path:
    """Where the library of ``source`` built with ``flags`` lives (content-addressed; by
    default in the cache's ``kernels`` folder)."""
    digest = hashlib.sha256(source.read_bytes() + "\0".join((COMPILER, *flags)).encode())
    folder = build_dir if build_dir is not None else cache_dir() / "kernels"
    return folder / f"{source.stem}.{digest.hexdigest()[:16]}.so"


def _digest_file(library: Path) -> Path:
    """The file beside a library that records the hash of the library as it was built."""
    return library.with_name(library.name + ".sha256")


def _verified(library: Path) -> bool:
    """A cached library is used only when its bytes hash to what its build recorded."""
    record = _digest_file(library)
    if file_kind(record) != "a file" or file_kind(library) != "a file":
        return False
    try:
        return library.exists() and record.read_text(encoding="ascii").strip() == sha256(library)
    except (OSError, UnicodeDecodeError):
        return False


def compile_library(source: Path, flags: tuple[str, ...] = KERNEL_FLAGS,
                    build_dir: Path | None = None) -> Path:
    """Build ``source`` into its shared library unless that library exists already and
    hashes to what its build recorded; a library that does not is rebuilt, with a notice."""
    target = library_path(source, flags, build_dir)
    if _verified(target):
        return target
    if target.exists():
        notice(f"{target} has no recorded hash or does not match it; rebuilding it")
    if shutil.which(COMPILER) is None:
        raise BuildError(f"C compiler {COMPILER!r} not found: install gcc (or set CC) "
                         f"to build {source}")
    target.parent.mkdir(parents=True, exist_ok=True)
    _remove_stranded_builds(target)
    check_compile_memory(source, flags)
    fd, partial = tempfile.mkstemp(prefix=f".{target.name}.{process_token()}.", dir=target.parent)
    os.close(fd)
    try:
        result = _compile([COMPILER, *_wrapper(), *flags, "-o", partial, str(source), "-lm"])
        if result.returncode != 0:
            raise BuildError(f"{COMPILER} failed on {source}:\n{result.stderr.strip()[:2000]}")
        os.chmod(partial, 0o755)
        write_atomically(_digest_file(target), sha256(Path(partial)).encode() + b"\n")
        os.replace(partial, target)
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    return target


def _remove_stranded_builds(target: Path) -> None:
    """Delete the partial libraries of ``target`` that builds killed mid-way left (their names
    carry their process, :func:`~coopctl.model_format.staging.process_token`, now gone)."""
    prefix = f".{target.name}."
    for path in target.parent.glob(f"{glob.escape(prefix)}*"):
        token = path.name[len(prefix):].rpartition(".")[0]
        if token_gone(token) and path.is_file():
            path.unlink(missing_ok=True)
            notice(f"removed {path}, the partial library of a build whose process is gone")


def _compile(command: list[str]) -> subprocess.CompletedProcess:
    """Run the compiler in a process group of its own, so that a stop signal (Ctrl-C, SIGTERM,
    SIGHUP: :class:`~coopctl.model_format.interrupt.Interrupted`, whatever a rollout made of
    them) ends it and its own children (``cc1``, ``as``) at once, its partial output then
    deleted by the caller; a compiler killed by a signal is an interruption too."""
    with signals_interrupt(STOP_SIGNALS):
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   errors="replace", process_group=0, preexec_fn=_dies_with_parent())
        try:
            out, err = process.communicate()
        except BaseException:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
            raise
    if process.returncode < 0 and -process.returncode in STOP_SIGNALS:
        raise Interrupted(-process.returncode)
    return subprocess.CompletedProcess(command, process.returncode, out, err)


def _wrapper() -> list[str]:
    """gcc's ``-wrapper`` that starts each of its own programs (``cc1``, ``as``, ``collect2``)
    with the parent-death signal too (util-linux ``setpriv``), where there is one: a killed
    command then leaves no compiler process at all."""
    if os.path.basename(COMPILER) != "gcc" or shutil.which("setpriv") is None:
        return []
    return ["-wrapper", "setpriv,--pdeathsig,KILL"]


def _dies_with_parent():
    """What a compiler child runs before it starts on Linux: it is killed when its parent
    dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``), so that a killed command leaves no compiler
    running (the signal is not inherited: :func:`_wrapper` passes it on); None elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except AttributeError:
        return None
    pr_set_pdeathsig = 1
    return lambda: prctl(pr_set_pdeathsig, signal.SIGKILL)


def load_functions(source: Path, names: Sequence[str], flags: tuple[str, ...] = KERNEL_FLAGS,
                   build_dir: Path | None = None) -> tuple[dict[str, ca.Function], Path]:
    """The functions ``names`` of the (verified, built if needed) library of ``source``,
    as ``casadi.external`` functions. A library that fails to load is rebuilt once; if the
    rebuilt one fails too, the error names the file to delete."""
    for attempt in range(2):
        library = compile_library(source, flags, build_dir)
        try:
            return {name: ca.external(name, str(library)) for name in names}, library
        except RuntimeError as error:
            if attempt:
                raise BuildError(f"cannot load the compiled library {library} "
                                 f"({str(error).splitlines()[-1][:200]}); delete it and "
                                 f"{_digest_file(library).name} and try again") from None
            notice(f"{library} fails to load; rebuilding it")
            library.unlink(missing_ok=True)          # ours: named by the hash of its source
            _digest_file(library).unlink(missing_ok=True)
    raise AssertionError("unreachable")


def compiler_version() -> str:
    try:
        out = subprocess.run([COMPILER, "--version"], capture_output=True, text=True)
    except OSError:
        return "unavailable"
    return out.stdout.splitlines()[0] if out.stdout else "unknown"
