"""docs/deploy-c.md runs as written (tests/doc_blocks.py: its files written, its shell and
Python blocks run in order in an empty folder), and what it prints is what the page says."""
from __future__ import annotations

import re
from pathlib import Path

from doc_blocks import blocks, run_page

PROJECT = Path(__file__).resolve().parent.parent
DOC = PROJECT / "docs" / "deploy-c.md"


def test_every_block_of_the_deployment_guide_runs(tmp_path):
    kinds = {b["language"] for b in blocks(DOC)}
    assert {"sh", "python", "c", "cpp", "cmake"} <= kinds
    output = run_page(DOC, tmp_path)
    assert re.search(r"^ns per step: \d+$", output, re.MULTILINE)
    assert re.search(r"^200 steps at 1 kHz", output, re.MULTILINE)
    assert "refused: coopctl:" in output and output.count("200 steps at 1 kHz") == 2
    assert (tmp_path / "mixed_team_controller" / "coopctl_controller.h").exists()
