"""Per-call time of a CasADi-generated C function, measured inside C.

``time_in_c(library_path, function_name, inputs)`` measures how long one call of
the generated C entry point ``NAME(arg, res, iw, w, mem)`` takes when it is called
from C in a tight loop: no Python, ctypes or CasADi ``Function`` machinery is in
the timed region, only the call through a function pointer plus one load of an
output value. It is the figure to compare with "ns per SX instruction"
estimates, not with the cost of calling the function from Python.

How it works:

* A small generic C harness (``_HARNESS_SOURCE`` below) is compiled once with
  ``gcc -O2 ... -ldl``; the executable is cached in the cache folder's ``c_timing/``
  (``COOPCTL_CACHE`` or the user cache), keyed by a hash of the source and the compiler flags.
* The harness ``dlopen()``s the library, looks up ``NAME``, ``NAME_work``,
  ``NAME_n_in``, ``NAME_n_out``, ``NAME_sparsity_in`` and ``NAME_sparsity_out``
  (``NAME_name_in``, ``NAME_checkout``/``_release``, ``NAME_incref``/``_decref``
  are used when present), checks the given input sizes against the nonzero
  counts of the input sparsities (CasADi writes dense patterns in the compact
  form ``{nrow, ncol, 1}``), allocates ``arg``/``res``/``iw``/``w`` as
  ``NAME_work`` asks, and reads the input values from a binary file of
  concatenated doubles written by Python.
* It calls the function once to warm up, then grows a call count until one batch
  lasts about ``min_time / repeats`` seconds, and runs ``repeats`` batches of
  that many calls, each timed with ``clock_gettime(CLOCK_MONOTONIC)``. After every
  call the first output nonzero is added to an accumulator that ends in a
  ``volatile`` sink, so the calls cannot be optimised away.
* The harness prints the per-call time of each batch; Python returns their
  median and minimum.

The values are passed in CasADi's column-major nonzero order; the functions are
assumed to use ``casadi_int = long long int`` and ``casadi_real = double`` (the
CasADi defaults). Use it from the benchmark script with ``tests/`` on the path::

    from c_timing import time_in_c
    time_in_c(rob.library, "paper_M1", [q, p])
    # -> {"median_ns": ..., "min_ns": ..., "calls": ...}
"""
from __future__ import annotations

import hashlib
import os
import statistics
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from coopctl.model_format.build import cache_dir

__all__ = ["time_in_c"]

_BUILD_DIR = cache_dir() / "c_timing"
_CFLAGS = ("-O2", "-std=c11", "-Wall", "-Wextra")

_HARNESS_SOURCE = r"""
/* c_timing harness: time a CasADi-generated C function from C.
 * usage: harness LIBRARY NAME INPUT_FILE REPEATS MIN_TIME NNZ_0 NNZ_1 ...
 * stdout: "calls N" then one "ns_per_call X" line per batch.
 * exit 2: the given input sizes do not match the function; exit 3: library,
 * symbol or evaluation error; exit 1: usage or I/O error. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef long long int casadi_int;
typedef double casadi_real;
typedef int (*eval_t)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
typedef int (*work_t)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef casadi_int (*count_t)(void);
typedef const casadi_int *(*sparsity_t)(casadi_int);
typedef const char *(*name_t)(casadi_int);
typedef int (*checkout_t)(void);
typedef void (*release_t)(int);
typedef void (*ref_t)(void);

static void *lib;
static const char *fname;
volatile casadi_real sink;  /* keeps the output loads, hence the calls, alive */

/* Look up NAME<suffix>; exit if it is required and absent. */
static void *sym(const char *suffix, int required) {
  char buf[1024];
  snprintf(buf, sizeof buf, "%s%s", fname, suffix);
  void *p = dlsym(lib, buf);
  if (!p && required) {
    fprintf(stderr, "symbol '%s' not found in the library\n", buf);
    exit(3);
  }
  return p;
}

/* Nonzeros of a CasADi compressed-column sparsity [nrow, ncol, colind..., row...];
 * a dense pattern is written compactly as [nrow, ncol, 1] (colind[0] is 0 otherwise). */
static casadi_int nnz(const casadi_int *sp) {
  if (!sp) return 0;
  return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]];
}

static long long now_ns(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static eval_t f;
static const casadi_real **arg;
static casadi_real **res;
static casadi_int *iw;
static casadi_real *w;
static int mem;
static const casadi_real *probe;  /* one output nonzero, read after every call */

/* Run n calls; return the elapsed time in ns. */
static long long batch(long long n) {
  casadi_real acc = 0;
  int rc = 0;
  long long t0 = now_ns();
  for (long long i = 0; i < n; ++i) {
    rc |= f(arg, res, iw, w, mem);
    acc += *probe;
  }
  long long t1 = now_ns();
  sink = acc;
  if (rc) {
    fprintf(stderr, "%s returned a nonzero status during timing\n", fname);
    exit(3);
  }
  return t1 - t0;
}

int main(int argc, char **argv) {
  if (argc < 6) {
    fprintf(stderr, "usage: %s LIBRARY NAME INPUT_FILE REPEATS MIN_TIME NNZ...\n", argv[0]);
    return 1;
  }
  fname = argv[2];
  int repeats = atoi(argv[4]);
  double min_time = atof(argv[5]);
  int n_given = argc - 6;
  if (repeats < 1) { fprintf(stderr, "REPEATS must be >= 1\n"); return 1; }

  lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!lib) { fprintf(stderr, "cannot load the library: %s\n", dlerror()); return 3; }
  f = (eval_t)sym("", 1);
  work_t work = (work_t)sym("_work", 1);
  casadi_int n_in = ((count_t)sym("_n_in", 1))();
  casadi_int n_out = ((count_t)sym("_n_out", 1))();
  sparsity_t sp_in = (sparsity_t)sym("_sparsity_in", 1);
  sparsity_t sp_out = (sparsity_t)sym("_sparsity_out", 1);
  name_t name_in = (name_t)sym("_name_in", 0);
  checkout_t checkout = (checkout_t)sym("_checkout", 0);
  release_t release = (release_t)sym("_release", 0);
  ref_t incref = (ref_t)sym("_incref", 0), decref = (ref_t)sym("_decref", 0);

  /* Validate the input sizes before anything else. */
  int bad = n_given != n_in;
  for (casadi_int i = 0; i < n_in && i < n_given; ++i)
    bad |= atoll(argv[6 + i]) != nnz(sp_in(i));
  if (bad) {
    fprintf(stderr, "%s expects %lld input(s):\n", fname, n_in);
    for (casadi_int i = 0; i < n_in; ++i) {
      const casadi_int *sp = sp_in(i);
      const char *nm = name_in ? name_in(i) : 0;
      fprintf(stderr, "  input %lld (%s): %lld nonzeros (%lldx%lld%s)\n", i, nm ? nm : "?",
              nnz(sp), sp[0], sp[1], sp[2] == 1 || nnz(sp) == sp[0] * sp[1] ? "" : ", sparse");
    }
    fprintf(stderr, "got %d input(s) with sizes:", n_given);
    for (int i = 0; i < n_given; ++i) fprintf(stderr, " %s", argv[6 + i]);
    fprintf(stderr, "\n");
    return 2;
  }

  /* Input values: the concatenated nonzeros of all inputs, as doubles. */
  casadi_int total = 0;
  for (casadi_int i = 0; i < n_in; ++i) total += nnz(sp_in(i));
  casadi_real *data = malloc(sizeof(casadi_real) * (total + 1));
  FILE *fp = fopen(argv[3], "rb");
  if (!data || !fp) { fprintf(stderr, "cannot read the input file %s\n", argv[3]); return 1; }
  size_t got = fread(data, sizeof(casadi_real), (size_t)total + 1, fp);
  fclose(fp);
  if (got != (size_t)total) {
    fprintf(stderr, "input file holds %zu%s doubles, expected %lld\n", got,
            got > (size_t)total ? " or more" : "", total);
    return 2;
  }

  /* Work vectors as NAME_work asks; unused pointer slots stay NULL. */
  casadi_int sz_arg = 0, sz_res = 0, sz_iw = 0, sz_w = 0;
  if (work(&sz_arg, &sz_res, &sz_iw, &sz_w)) { fprintf(stderr, "%s_work failed\n", fname); return 3; }
  if (sz_arg < n_in) sz_arg = n_in;
  if (sz_res < n_out) sz_res = n_out;
  arg = calloc(sz_arg + 1, sizeof *arg);
  res = calloc(sz_res + 1, sizeof *res);
  iw = calloc(sz_iw + 1, sizeof *iw);
  w = calloc(sz_w + 1, sizeof *w);
  static const casadi_real zero = 0;
  probe = &zero;
  if (!arg || !res || !iw || !w) { fprintf(stderr, "out of memory\n"); return 1; }
  for (casadi_int i = 0, off = 0; i < n_in; off += nnz(sp_in(i)), ++i) arg[i] = data + off;
  for (casadi_int i = 0; i < n_out; ++i) {
    casadi_int k = nnz(sp_out(i));
    res[i] = calloc(k + 1, sizeof(casadi_real));
    if (!res[i]) { fprintf(stderr, "out of memory\n"); return 1; }
    if (k > 0 && probe == &zero) probe = res[i];
  }

  if (incref) incref();
  mem = checkout ? checkout() : 0;
  if (mem < 0) { fprintf(stderr, "%s_checkout failed\n", fname); return 3; }
  if (f(arg, res, iw, w, mem)) { fprintf(stderr, "%s returned a nonzero status\n", fname); return 3; }

  /* Calibrate: grow the call count until one batch lasts target ns. */
  double target = 1e9 * min_time / repeats;
  long long n = 1;
  for (;;) {
    long long t = batch(n);
    if (t >= target) break;
    double scale = t > 0 ? 1.05 * target / t : 10.0;
    if (scale > 10.0) scale = 10.0;
    if (scale < 1.1) scale = 1.1;
    n = (long long)(n * scale) + 1;
  }

  printf("calls %lld\n", n);
  for (int r = 0; r < repeats; ++r) printf("ns_per_call %.6f\n", (double)batch(n) / n);

  if (release) release(mem);
  if (decref) decref();
  return 0;
}
"""


def _harness() -> Path:
    """Path of the compiled harness, compiling it on first use."""
    key = hashlib.sha256((_HARNESS_SOURCE + "\0" + " ".join(_CFLAGS)).encode()).hexdigest()[:16]
    exe = _BUILD_DIR / f"harness-{key}"
    if exe.exists():
        return exe
    _BUILD_DIR.mkdir(parents=True, exist_ok=True)
    src = _BUILD_DIR / f"harness-{key}.c"
    src.write_text(_HARNESS_SOURCE)
    tmp = _BUILD_DIR / f"harness-{key}.{os.getpid()}.tmp"
    proc = subprocess.run(["gcc", *_CFLAGS, "-o", str(tmp), str(src), "-ldl"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"c_timing: compiling the harness failed:\n{proc.stderr}")
    os.replace(tmp, exe)  # atomic, so concurrent first uses do not clash
    return exe


def time_in_c(library_path, function_name: str, inputs, repeats: int = 7,
              min_time: float = 0.2) -> dict:
    """Time one call of ``function_name`` from the CasADi-generated ``library_path`` in C.

    ``inputs`` holds one 1-D float array per function input, with exactly the
    input's nonzeros in CasADi's column-major order. ``repeats`` batches are run,
    lasting about ``min_time`` seconds together (plus as much again for the
    calibration). Returns ``{"median_ns", "min_ns"}`` per call over the batches
    and ``"calls"``, the number of calls per batch.

    Raises ``FileNotFoundError`` for a missing library, ``ValueError`` for inputs of
    the wrong number or size (the message lists the expected sizes) and
    ``RuntimeError`` for a missing symbol or a failing evaluation.
    """
    library = Path(library_path).resolve()  # absolute: dlopen would search the path otherwise
    if not library.is_file():
        raise FileNotFoundError(f"c_timing: no library at {library}")
    if repeats < 1 or min_time < 0:
        raise ValueError("c_timing: need repeats >= 1 and min_time >= 0")
    arrays = [np.asarray(x, dtype=np.float64) for x in inputs]
    for i, a in enumerate(arrays):
        if a.ndim != 1:
            raise ValueError(f"c_timing: input {i} has shape {a.shape}; pass the nonzeros "
                             "as a 1-D array (column-major)")
    exe = _harness()
    with tempfile.TemporaryDirectory(prefix="c_timing-") as tmp:
        values = Path(tmp) / "inputs.bin"
        np.concatenate(arrays or [np.empty(0)]).astype("<f8").tofile(values)
        command = [str(exe), str(library), function_name, str(values), str(int(repeats)),
                   repr(float(min_time)), *(str(a.size) for a in arrays)]
        proc = subprocess.run(command, capture_output=True, text=True,
                              timeout=120 + 10 * min_time)
    if proc.returncode != 0:
        message = f"c_timing: {function_name} in {library}: {proc.stderr.strip()}"
        raise ValueError(message) if proc.returncode == 2 else RuntimeError(message)
    calls, per_call = 0, []
    for line in proc.stdout.splitlines():
        key, value = line.split()
        if key == "calls":
            calls = int(value)
        elif key == "ns_per_call":
            per_call.append(float(value))
    return {"median_ns": statistics.median(per_call), "min_ns": min(per_call), "calls": calls}
