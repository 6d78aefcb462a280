"""``export_controller(scenario, out)``: a scenario's controller as a C package in the folder
``out`` (``coopctl export-controller``), written by the output rules: ``out`` must be new,
empty or a folder coopctl wrote, checked before any work, and the package appears whole or
not at all (:class:`~coopctl.report.output_folder.OutputFolder`)."""
from __future__ import annotations

import importlib.metadata
from pathlib import Path

from coopctl.control.controller import Controller
from coopctl.control.structure import load_team
from coopctl.deploy.c_sources import header, params_default, source, template
from coopctl.deploy.example_run import RECORDED_SECONDS, csv_text, example_run
from coopctl.deploy.interface import c_interface
from coopctl.model_format.errors import InputError
from coopctl.report.output_folder import OutputFolder
from coopctl.sim.description import Scenario

KIND = "controller"
"""What the folder's marker says coopctl wrote it as."""

STATIC_FILES = ("coopctl_controller.hpp", "Makefile", "CMakeLists.txt", "example/main.c", "example/compare.c")
"""Files of the package that are the same for every controller (``coopctl/deploy/templates``)."""


def _version() -> str:
    try:
        return importlib.metadata.version("coopctl")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


def export_controller(scenario: Scenario, out: str | Path, option: str | None = None) -> Path:
    """Write the C package of ``scenario``'s controller into the folder ``out`` and return its
    path; ``option`` names where ``out`` came from in a refusal (``InputError``), e.g. ``--out``."""
    sizes = {(rob.name, rob.dims.coordinates, rob.dims.quasi_velocities)
             for rob in load_team(scenario.controller).robots}
    if len({size[1:] for size in sizes}) > 1:
        # the C API's per-robot arrays are rows of one width
        raise InputError(scenario.source, "robot", "the C export takes robots of one size (coordinates, "
                         "quasi-velocities); this team mixes " + ", ".join(f"{name} ({n_q}, {n_zeta})"
                                                                         for name, n_q, n_zeta in sorted(sizes)))
    folder = OutputFolder(out, KIND, option)
    controller = Controller(scenario)
    c = c_interface(controller, scenario.name, scenario.description or scenario.name)
    run = example_run(scenario, controller, c)
    provenance = (f"Exported by coopctl {_version()} from {Path(scenario.source).name} "
                  "(coopctl export-controller); export again rather than edit.")
    generated = controller.compiled.source
    irregular = len(run.t) - run.recorded
    long_gap = max(abs(b - a) for a, b in zip(run.t[run.recorded - 1:], run.t[run.recorded:]))
    readme = template("README.md")
    for key, value in {"SCENARIO": scenario.name, "DESCRIPTION": c.description, "PROVENANCE": provenance,
                       "RECORDED": str(run.recorded), "RECORDED_SECONDS": f"{RECORDED_SECONDS:g}",
                       "DT": f"{scenario.dt:g}", "IRREGULAR": str(irregular), "LONG_GAP": f"{long_gap:.3g}"}.items():
        readme = readme.replace(f"@{key}@", value)
    files = {"coopctl_controller.h": header(c, provenance),
             "coopctl_controller.c": source(generated.read_bytes(), generated.name, provenance),
             "params_default.h": params_default(c, provenance), "README.md": readme,
             **{name: template(name) for name in STATIC_FILES},
             "example/measurements.csv": csv_text(
                 f"{scenario.name}: {run.recorded} records of a model-plant run, then {irregular} calls at irregular "
                 f"times replaying them (exported by coopctl {_version()})", run.t, c.inputs, run.inputs),
             "example/expected.csv": csv_text(
                 f"{scenario.name}: Python's Controller.step on example/measurements.csv", run.t, c.outputs,
                 run.outputs)}

    def write(tmp: Path) -> None:
        for name, text in files.items():
            path = tmp / name
            path.parent.mkdir(exist_ok=True)
            path.write_text(text, encoding="utf-8")

    return folder.write(write)
