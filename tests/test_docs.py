"""Every code block of README.md and of every page under docs/ runs as written (the
convention of tests/doc_blocks.py, which docs/index.md states), each page in an empty folder
of its own; docs/deploy-c.md is run by tests/test_deploy_docs.py, which also checks what it
prints. The walk-through of docs/urdf-robots.md writes the shipped robot files as they are."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest

import coopctl
from conftest import PROJECT, ROBOTS
from doc_blocks import blocks, run_page

PAGES = sorted([PROJECT / "README.md", *(PROJECT / "docs").rglob("*.md")])
OWN_TEST = {PROJECT / "docs" / "deploy-c.md"}


@pytest.mark.parametrize("page", [p for p in PAGES if p not in OWN_TEST and blocks(p)],
                         ids=lambda p: str(p.relative_to(PROJECT)))
def test_every_block_runs_as_written(page, tmp_path):
    run_page(page, tmp_path)


def test_every_page_with_code_is_run():
    """No page is left out: those with blocks are the parametrized ones or have a test of their own."""
    assert OWN_TEST <= set(PAGES)
    assert {p.name for p in PAGES if blocks(p)} >= {"README.md", "urdf-robots.md", "deploy-c.md"}


def test_the_urdf_walk_through_writes_the_shipped_robot_files():
    files = [b for b in blocks(PROJECT / "docs" / "urdf-robots.md") if b["marker"] == "file"]
    assert [b["value"] for b in files] == ["tiago.toml", "ur5_base.toml"]
    for block in files:
        assert block["body"] == (ROBOTS / block["value"]).read_text(), block["value"]


def test_the_site_builds_without_a_warning(tmp_path):
    """`make docs`'s build: mkdocs --strict (a warning, a broken link or anchor, a docstring
    mkdocstrings cannot render, fails it), the API pages rendered from the docstrings and
    MODEL included from modelgen/MODEL.md itself."""
    site = tmp_path / "site"
    built = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                           cwd=PROJECT, capture_output=True, text=True)
    assert built.returncode == 0, built.stderr[-3000:]
    api = (site / "api" / "index.html").read_text()
    for name, module in coopctl._API.items():                 # every name the package exports
        assert f'id="{module}.{name}"' in api, name
    assert 'id="coopctl.model.robot.RobotModel.M1"' in api     # a kernel, inherited by the model
    model = (site / "model" / "index.html").read_text()
    first = (PROJECT / "modelgen" / "MODEL.md").read_text().splitlines()[0].lstrip("# ")
    assert first in model


def test_the_readmes_links_lead_somewhere():
    text = (PROJECT / "README.md").read_text()
    targets = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    assert targets
    missing = [t for t in targets if "://" not in t and not (PROJECT / t).exists()]
    assert missing == []


def test_the_architecture_page_lists_every_module():
    listed = set(re.findall(r"^\| `((?:coopctl|modelgen)/[\w/]+\.py)` \|", (PROJECT / "docs" / "architecture.md").read_text(),
                            re.MULTILINE))
    modules = {p.relative_to(PROJECT).as_posix() for package in ("coopctl", "modelgen")
               for p in (PROJECT / package).rglob("*.py") if p.name != "__init__.py"}
    assert listed == modules


def test_the_citation_and_the_changelog_name_this_version():
    citation = (PROJECT / "CITATION.cff").read_text()
    assert re.search(rf'^version: "{re.escape(coopctl.__version__)}"$', citation, re.MULTILINE)
    assert "Adaptive Tracking Control of Coordinated Nonholonomic Mobile Manipulators" in citation
    assert f"## [{coopctl.__version__}]" in (PROJECT / "CHANGELOG.md").read_text()
    assert "BSD 3-Clause" in (PROJECT / "LICENSE").read_text()
