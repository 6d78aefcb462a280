"""Installed as users install packages — a built wheel in a fresh virtual environment — the
package runs the paper scenario from any folder: the committed model ships with it, the
libraries go to the user cache, results and generated models to the working folder, and
nothing is written into site-packages."""
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from conftest import tracked_copy


def _files(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in folder.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh virtual environment with the wheel installed (its dependencies are this
    environment's, through a path entry, so that no download is needed)."""
    root = tmp_path_factory.mktemp("install")
    source = tracked_copy(root / "source")
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir",
                    str(root / "dist"), str(source)], check=True, capture_output=True)
    wheel = next((root / "dist").glob("coopctl-*.whl"))
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
                    "--no-index", "--quiet", str(wheel)], check=True, capture_output=True)
    return python, site


def test_the_wheel_runs_the_paper_scenario_from_any_folder(installed, tmp_path):
    python, site = installed
    before = _files(site)
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "COOPCTL_CACHE": str(tmp_path / "cache"), "PYTHONDONTWRITEBYTECODE": "1"}
    env.pop("COOPCTL_MODELS", None)
    run = subprocess.run([str(python), "-m", "coopctl", "run", "paper", "--duration", "0.5",
                          "--window", "0", "0.5"], capture_output=True, text=True, cwd=work, env=env)
    assert run.returncode == 0, run.stderr
    where = subprocess.run([str(python), "-c", "import coopctl; print(coopctl.__file__)"],
                           capture_output=True, text=True, cwd=work, env=env).stdout
    assert where.startswith(str(site))                     # the installed package, not the checkout
    assert (work / "results" / "paper" / "summary.json").exists()
    assert (work / "results" / "paper" / "fig2_internal_force.png").exists()
    assert list((tmp_path / "cache").rglob("*.so"))         # libraries in the user cache
    generate = subprocess.run([str(python), "-m", "modelgen", "generate",
                               str(site / "modelgen" / "robots" / "long_arm.toml")],
                              capture_output=True, text=True, cwd=work, env=env)
    assert generate.returncode == 0, generate.stderr
    assert (work / "generated" / "long_arm" / "manifest.json").exists()
    export = subprocess.run([str(python), "-m", "coopctl", "export-controller", "paper", "--out", "paper_c"],
                            capture_output=True, text=True, cwd=work, env=env)
    assert export.returncode == 0, export.stderr            # the C package's templates ship too
    assert (work / "paper_c" / "example" / "main.c").exists() and (work / "paper_c" / "Makefile").exists()
    assert _files(site) == before                          # nothing written into site-packages


def test_the_wheel_ships_its_type_marker_licence_and_version(installed, tmp_path):
    python, site = installed
    assert (site / "coopctl" / "py.typed").is_file()
    licences = list(site.glob("coopctl-*.dist-info/licenses/LICENSE"))
    assert licences and "BSD 3-Clause" in licences[0].read_text()
    version = subprocess.run([str(python), "-m", "coopctl", "--version"], capture_output=True, text=True, cwd=tmp_path)
    imported = subprocess.run([str(python), "-c", "import coopctl; print(coopctl.__version__)"],
                              capture_output=True, text=True, cwd=tmp_path)
    assert version.returncode == 0 and version.stdout == f"coopctl {imported.stdout.strip()}\n"
