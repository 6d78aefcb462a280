"""``python -m modelgen generate|urdf ROBOT.toml``: regenerate a model, or write its URDF."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from coopctl.errors import CoopctlError

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "generated"


def _generate(args: argparse.Namespace) -> int:
    from coopctl.build import compile_library
    from coopctl.manifest import check_manifest
    from modelgen.robot_file import load_robot_file

    start = time.perf_counter()
    description = load_robot_file(args.robot)
    out = Path(args.out) if args.out else DEFAULT_OUT / description.name
    problem = None if args.force else check_manifest(out, description.source)
    if not args.force and problem is None:
        library = compile_library(out / f"{description.name}_kernels.c")
        print(f"{out}: up to date ({library.name}); {time.perf_counter() - start:.2f} s")
        return 0
    if problem:
        print(f"{out}: regenerating ({problem})")

    timings: dict[str, float] = {}
    t = time.perf_counter()
    from modelgen.export import write_model
    from modelgen.object_model import derive_object_model
    from modelgen.robot_model import derive_robot_model
    timings["import sympy/casadi"] = time.perf_counter() - t
    t = time.perf_counter()
    model = derive_robot_model(description)
    object_model = derive_object_model()
    timings["derivation"] = time.perf_counter() - t
    manifest = write_model(out, model, object_model, timings)
    t = time.perf_counter()
    library = compile_library(out / manifest["library"]["source"])
    timings["compilation"] = time.perf_counter() - t

    base = manifest["base_parameters"]
    print(f"robot {description.name} ({description.quasi_velocities} quasi-velocities) "
          f"from {description.source}")
    print(f"  {len(manifest['parameters']['names'])} standard parameters -> "
          f"{len(base['names'])} base parameters:")
    for name, definition in base["definitions"].items():
        print(f"    {name} = {definition}")
    print("  functions (n_instructions):")
    for name, f in manifest["functions"].items():
        shapes = ", ".join("x".join(map(str, o["shape"])) for o in f["outputs"])
        print(f"    {name:<28} {f['n_instructions']:>6}  -> {shapes}")
    lines = sum(1 for _ in (out / manifest["library"]["source"]).open())
    print(f"  wrote {out}/ ({lines} lines of C), library {library.name}")
    print("  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()))
    print(f"  total {time.perf_counter() - start:.2f} s")
    return 0


def _urdf(args: argparse.Namespace) -> int:
    from modelgen.robot_file import load_robot_file
    from modelgen.urdf import robot_urdf

    description = load_robot_file(args.robot)
    text = robot_urdf(description)
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m modelgen", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    gen = commands.add_parser("generate", help="derive the model and generate its C kernels")
    gen.add_argument("robot", help="robot TOML file, e.g. modelgen/robots/paper.toml")
    gen.add_argument("--out", help="output directory (default generated/<robot name>/)")
    gen.add_argument("--force", action="store_true",
                     help="regenerate even when the manifest says the model is up to date")
    gen.set_defaults(run=_generate)
    urdf = commands.add_parser("urdf", help="write the robot as URDF")
    urdf.add_argument("robot", help="robot TOML file")
    urdf.add_argument("--out", help="output file (default: standard output)")
    urdf.set_defaults(run=_urdf)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except CoopctlError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
