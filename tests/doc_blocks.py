"""The code blocks of a Markdown page, run as written (the convention docs/index.md states):

- a block after ``<!-- file: NAME -->`` is written to NAME in the page's folder (TOML is parsed
  first);
- ``sh`` blocks run in bash (``-euo pipefail``) with this Python's scripts first on PATH,
  ``python`` blocks in this Python, each block on its own, in the page's order;
- other ``toml`` blocks are parsed (excerpts of a file);
- ``text`` blocks are shown, not run (output, signatures, diagrams), and so is a block after
  ``<!-- not run: REASON -->``;
- any other block is an error.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

BLOCK = re.compile(r"(?:^<!-- (?P<marker>file|not run): (?P<value>[^>]*?) -->\n)?^```(?P<language>\w*)\n"
                   r"(?P<body>.*?)^```$", re.MULTILINE | re.DOTALL)
SHOWN = {"text"}


def blocks(page: Path) -> list[dict]:
    """The page's code blocks in order: language, body, and the marker before it. A fence
    that does not start its line (a block inside a list) is refused: it would not be run."""
    text = page.read_text(encoding="utf-8")
    assert not re.search(r"^[ \t]+```", text, re.MULTILINE), f"{page.name}: an indented code block"
    return [m.groupdict() for m in BLOCK.finditer(text)]


def run_page(page: Path, folder: Path) -> str:
    """Run every block of ``page`` in ``folder``; what the shell blocks printed. A block that
    fails raises AssertionError naming the page and showing the block and its output."""
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "PIP_DISABLE_PIP_VERSION_CHECK": "1"}
    printed = []
    for block in blocks(page):
        language, body, marker = block["language"], block["body"], block["marker"]
        if marker == "file":
            if language == "toml":
                tomllib.loads(body)
            (folder / block["value"]).write_text(body, encoding="utf-8")
        elif marker == "not run":
            assert block["value"].strip(), f"{page.name}: a block not run says why"
        elif language == "toml":
            tomllib.loads(body)
        elif language in ("sh", "python"):
            command = ["bash", "-euo", "pipefail", "-c"] if language == "sh" else [sys.executable, "-c"]
            done = subprocess.run([*command, body], cwd=folder, env=env, capture_output=True, text=True)
            assert done.returncode == 0, f"{page.name}:\n{body}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
            printed.append(done.stdout)
        else:
            assert language in SHOWN, f"{page.name}: a {language or 'plain'} block that does not run:\n{body}"
    return "".join(printed)
