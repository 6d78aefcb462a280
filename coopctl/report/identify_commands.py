"""What ``coopctl excite``, ``coopctl drive`` and ``coopctl identify`` do (the command line only
parses their options): an excitation file, a log of it driven on a plant, and the
identification of a robot from its logs (:mod:`coopctl.studies.identify`) into a results
folder (:mod:`coopctl.report.identification`)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from coopctl.model_format.errors import notice

RESULTS = Path("results")


def excite_command(args: argparse.Namespace) -> int:
    """``coopctl excite ROBOT_FILE [--duration S] [--out FILE]``."""
    from coopctl.model_format.files import check_output_file, write_atomically
    from coopctl.studies.identify.excitation import DEFAULTS, HEADER, excitation_text, optimise
    from coopctl.studies.identify.robot_file import model_of

    rob = model_of(args.robot_file)
    out = Path(args.out) if args.out else Path(f"{rob.name}_excitation.toml")
    check_output_file(out, f"# {HEADER}", "coopctl excite")
    given = {key: getattr(args, key) for key in DEFAULTS if getattr(args, key) is not None}
    options = {**DEFAULTS, **given}
    started = time.perf_counter()
    exc, quality = optimise(rob, **options)
    write_atomically(out, excitation_text(exc, quality, Path(args.robot_file), out, options["seed"],
                                          options["iterations"]).encode())
    print(f"wrote {out}: {exc.duration:g} s of {rob.name}, period {exc.period:g} s, {exc.harmonics} harmonics; "
          f"condition number {quality.condition_number:.4g} (columns scaled), largest effort share "
          f"{quality.torque_share.max():.2f}; {time.perf_counter() - started:.3g} s")
    return 0


def drive_command(args: argparse.Namespace) -> int:
    """``coopctl drive EXCITATION [--plant model|mujoco] [--spread S --seed K] [--out DIR]``."""
    import numpy as np

    from coopctl.report.output_folder import OutputFolder
    from coopctl.studies.identify.drive import drive, true_parameters
    from coopctl.studies.identify.excitation import check_robot, read_excitation
    from coopctl.studies.identify.logs import TRAJECTORY
    from coopctl.studies.identify.robot_file import model_of

    exc, robot_file = read_excitation(args.excitation)
    rob = model_of(robot_file)
    check_robot(exc, rob, Path(args.excitation))
    name = f"{Path(args.excitation).stem}-{args.plant}" + (f"-spread{args.spread:g}-seed{args.seed}" if args.spread else "")
    folder = OutputFolder(Path(args.out) if args.out else RESULTS / name, "drive", "--out" if args.out else None)
    truth = true_parameters(rob, args.spread, args.seed)
    started = time.perf_counter()
    log = drive(rob, exc, args.plant, truth)
    wall = time.perf_counter() - started

    def write(tmp: Path) -> None:
        np.savez(tmp / TRAJECTORY, **log.arrays(rob.name), plant=np.array(args.plant),
                 true_parameters=truth, standard_names=np.array(rob.standard_names),
                 true_base=rob.to_base(truth), base_names=np.array(rob.base_names))

    path = folder.write(write)
    print(f"drove {args.excitation} on the {args.plant} plant ({rob.name}"
          f"{f', inertials ±{args.spread:g}, seed {args.seed}' if args.spread else ''}): {exc.duration:g} s in "
          f"{wall:.3g} s; log in {path / TRAJECTORY}")
    return 0


def identify_command(args: argparse.Namespace) -> int:
    """``coopctl identify ROBOT_FILE LOG... [--heldout LOG...] [--out DIR]``."""
    from coopctl.model.body_tree import body_tree
    from coopctl.model_format.errors import InputError
    from coopctl.report.identification import identification_summary, torque_figure, write_identification
    from coopctl.report.output_folder import OutputFolder
    from coopctl.studies.identify.filtering import DEFAULT_CUTOFF
    from coopctl.studies.identify.identification import identify
    from coopctl.studies.identify.logs import read_log
    from coopctl.studies.identify.robot_file import form_of, identified_files, model_of

    rob = model_of(args.robot_file)
    folder = OutputFolder(Path(args.out) if args.out else RESULTS / f"{rob.name}-identify", "identify",
                          "--out" if args.out else None)
    logs = [read_log(path, rob) for path in args.logs]
    heldout = [read_log(path, rob) for path in args.heldout or ()]
    result = identify(rob, logs, heldout, cutoff=DEFAULT_CUTOFF if args.cutoff is None else args.cutoff,
                      consistent=not args.no_lmi, form=form_of(args.robot_file, rob))
    if result.consistent_note and not args.no_lmi:
        notice(f"{result.consistent_note}; the least-squares estimate is written without it")
    header = (f"written by coopctl identify from {args.robot_file} and {len(logs)} log(s): "
              f"{'the physically consistent fit' if result.consistent else 'the weighted least-squares estimate'}")
    try:
        files, not_written = identified_files(args.robot_file, rob, result.standard, header), None
    except InputError as error:
        files, not_written = {}, str(error)
        notice(f"no robot file written: {error}")
    actuators = list(body_tree(rob).torques)
    summary = identification_summary(result, actuators, rob.standard_names, Path(args.robot_file), args.logs,
                                     args.heldout or (), sorted(files), not_written)
    figure = None
    if not args.no_figures:
        try:
            import matplotlib  # noqa: F401
            figure = lambda: torque_figure(result, actuators)  # noqa: E731
        except ModuleNotFoundError:
            notice("no figure drawn: matplotlib is not installed (pip install 'coopctl[plots]')")
    path = write_identification(folder, summary, files, figure)
    _print(result, actuators)
    print(f"  results in {path}" + (f"; robot file {path / next(n for n in files if n.endswith('.toml'))}"
                                     if files else ""))
    return 0


def _print(result, actuators: list[str]) -> None:
    import numpy as np

    wls = result.wls
    print(f"{result.robot}: {len(result.base_names)} base parameters from {result.fitted_samples} filtered samples "
          f"(cut-off {result.cutoff:g} Hz); condition number {wls.condition_number:.4g} (columns scaled), "
          f"{wls.condition_number_raw:.4g} raw; {result.seconds['least_squares']:.3g} s least squares"
          + (f", {result.seconds['consistent']:.3g} s consistent fit ({result.consistent.solver})"
             if result.consistent else ""))
    print(f"  {'base parameter':<32} {'nominal':>12} {'estimate':>12} {'rel. std':>9}"
          + (f" {'consistent':>12}" if result.consistent else ""))
    for k, name in enumerate(result.base_names):
        line = f"  {name:<32} {result.nominal[k]:12.5g} {wls.estimate[k]:12.5g} {wls.relative_std[k]:9.2e}"
        print(line + (f" {result.consistent.base[k]:12.5g}" if result.consistent else ""))
    print(f"  {'held-out torque RMS':<32} {'nominal':>12} {'identified':>12} {'ratio':>9}")
    for k, name in enumerate(actuators):
        ratio = result.heldout_rms[k] / result.nominal_rms[k] if result.nominal_rms[k] > 0 else np.inf
        print(f"  {name:<32} {result.nominal_rms[k]:12.4g} {result.heldout_rms[k]:12.4g} {ratio:9.3g}")
    sys.stdout.flush()

