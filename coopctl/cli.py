"""``coopctl``: the command line of the runtime (see the README for each command)."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from coopctl.errors import CoopctlError


def _info(args: argparse.Namespace) -> int:
    from coopctl.kernels import load_robot

    rob = load_robot(args.robot)
    print(f"{rob.name}: {rob.manifest['description']}")
    print(f"  model {rob.directory}, library {rob.library.name}")
    print(f"  quasi-velocities {rob.quasi_velocities}: zeta_dot = "
          f"[{', '.join(rob.manifest['quasi_velocities']['zeta_dot'])}]")
    print("  geometry: " + ", ".join(f"{k} = {v:g}" for k, v in rob.geometry.items()))
    print(f"  {len(rob.physical_names)} standard parameters -> {len(rob.base_names)} base parameters "
          "(value for the robot file's inertials):")
    base = rob.to_base(rob.physical_defaults())
    for (name, definition), value in zip(rob.base_definitions.items(), base):
        print(f"    {name:<20} = {value:10.4g}   {definition}")
    rng = np.random.default_rng(0)
    q, zd, p = rng.normal(size=5), rng.normal(size=4), rob.physical_defaults()
    print("  per-call time from Python (median of 5 x 2000 calls):")
    for name, call in (("M1", lambda: rob.M1(q, p)), ("C1", lambda: rob.C1(q, zd, p)),
                       ("Y", lambda: rob.Y(q, zd, zd, zd)), ("J_e", lambda: rob.J_e(q))):
        times = []
        for _ in range(5):
            start = time.perf_counter()
            for _ in range(2000):
                call()
            times.append((time.perf_counter() - start) / 2000)
        count = rob.manifest["functions"][f"{rob.name}_{name}"]["n_instructions"]
        print(f"    {name:<4} {np.median(times) * 1e6:6.2f} us   ({count} instructions)")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="coopctl", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    info = commands.add_parser("info", help="describe a generated robot model")
    info.add_argument("robot", nargs="?", default="paper",
                      help="a model name under generated/ or a model directory (default paper)")
    info.set_defaults(run=_info)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except CoopctlError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
