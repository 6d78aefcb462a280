"""The memory check covers a cold compile: before gcc starts, its peak is estimated from the
size of the C (coopctl.model_format.build.COMPILE_MEMORY) and a compile that would not fit is
refused; the estimate covers the whole process tree's peak (this process and gcc's) within 1.25×
for a cold compile of TIAGo's kernels (a long compile: in `make test-slow`)."""
from __future__ import annotations

import re
import sys

import pytest

from conftest import PROJECT
from coopctl.model_format import build
from test_memory import tree_peak

TIAGO_KERNELS = PROJECT / "coopctl" / "models" / "tiago" / "tiago_kernels.c"


def test_a_compile_that_would_not_fit_is_refused_before_gcc_starts(tmp_path, monkeypatch):
    source = tmp_path / "big.c"
    source.write_text("int f(void) { return 1; }\n" + "/* padding */\n" * 100_000)     # 1.4 MB
    started = []
    monkeypatch.setattr(build, "_compile", lambda command: started.append(command))
    monkeypatch.setattr(build, "available_memory", lambda: 200 << 20)
    with pytest.raises(build.BuildError, match=r"compiling .*big\.c \(1\.4 MB of C\) takes ≈ 0\.3.* GiB at gcc's "
                                               r"peak, more than 90% of the memory available \(0\.195 GiB\)"):
        build.compile_library(source, build_dir=tmp_path / "libs")
    assert started == [] and list((tmp_path / "libs").iterdir()) == []


def test_the_estimate_grows_with_the_c_and_its_optimisation():
    """Per byte of C, from the table; an unknown level is given the most memory."""
    size = TIAGO_KERNELS.stat().st_size
    for level, (base, per_byte) in build.COMPILE_MEMORY.items():
        assert build.compile_memory(TIAGO_KERNELS, (level, "-fPIC")) == base + per_byte * size
    assert build.compile_memory(TIAGO_KERNELS, ("-O3",)) == max(base + per_byte * size
                                                                for base, per_byte in build.COMPILE_MEMORY.values())


COLD = """
import logging, sys
from pathlib import Path
from coopctl.model_format.build import compile_library
from coopctl.model_format.errors import log_to_stderr
log_to_stderr(logging.DEBUG)
compile_library(Path(sys.argv[1]), build_dir=Path(sys.argv[2]))
"""


@pytest.mark.slow
def test_the_estimate_covers_a_cold_compiles_peak(tmp_path):
    peak, err = tree_peak([sys.executable, "-c", COLD, str(TIAGO_KERNELS), str(tmp_path)])
    estimate = float(re.search(r"memory: compiling .* \(peak ([0-9.e+]+) MiB\)", err).group(1)) * 2**20
    print(f"cold compile of {TIAGO_KERNELS.name}: peak {peak / 2**20:.0f} MiB, estimate {estimate / 2**20:.0f} MiB, "
          f"ratio {peak / estimate:.3f}")
    assert 0.8 <= peak / estimate <= 1.25, (peak / 2**20, estimate / 2**20)      # within 1.25× either way
