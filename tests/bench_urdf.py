"""URDF robots (MODEL §9), part of ``make bench`` (or ``python tests/bench_urdf.py``):

1. cold ``python -m modelgen generate`` of each shipped URDF robot (fresh output folder and
   library cache): wall time, peak memory of the command and its compiler, stages, C size;
2. the compiled M¹, C¹, Y and gripper Jacobian called from Python (and inside C) against
   Pinocchio's crba, rnea, computeJointTorqueRegressor and computeFrameJacobian on the same
   model, called from Python: medians of repeated calls, one run;
3. how generation grows with the number of joints: TIAGo with 2, 4, 6, 7 and 8 free joints
   (the rest of the arm locked at 0).

Not a test: nothing here asserts.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

HERE = Path(__file__).resolve().parent
PROJECT = HERE.parent
sys.path.insert(0, str(HERE))

from bench import python_call_time  # noqa: E402
from c_timing import time_in_c  # noqa: E402
from test_urdf_oracle import Case, ROBOT_FILES  # noqa: E402

ROBOTS = PROJECT / "modelgen" / "robots"
TARGETS_S = {"tiago": 120.0, "ur5_base": 60.0, "so101_base": 60.0, "paper": 3.0}
ARM = ("arm_1_joint", "arm_2_joint", "arm_3_joint", "arm_4_joint", "arm_5_joint", "arm_6_joint", "arm_7_joint")
MEASURE = """import resource, subprocess, sys, time
start = time.perf_counter()
result = subprocess.run(sys.argv[1:], capture_output=True, text=True)
print(result.stdout)
sys.stderr.write(result.stderr)
print(f"wall {time.perf_counter() - start} rss_kb {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}")
sys.exit(result.returncode)
"""


def cold_generation(robot_file: Path) -> dict:
    """One cold generation: a new output folder and an empty library cache."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "model"
        result = subprocess.run([sys.executable, "-c", MEASURE, sys.executable, "-m", "modelgen", "generate",
                                 str(robot_file), "--out", str(out)], capture_output=True, text=True, cwd=PROJECT,
                                env={**os.environ, "COOPCTL_CACHE": str(Path(tmp) / "cache")})
        if result.returncode:
            raise RuntimeError(result.stderr)
        wall, rss = re.search(r"wall (\S+) rss_kb (\d+)", result.stdout).groups()
        stages = {name: float(seconds) for name, seconds in
                  re.findall(r"(\w[\w /]*?) ([\d.]+) s", re.search(r"stages: (.*)", result.stdout).group(1))}
        manifest = json.loads((out / "manifest.json").read_text())
        source = out / manifest["library"]["source"]
        functions = {name[len(manifest["robot"]) + 1:]: f["n_instructions"]
                     for name, f in manifest["functions"].items()}
        return {"wall_s": float(wall), "peak_rss_mb": int(rss) / 1024, "stages_s": stages,
                "c_bytes": source.stat().st_size, "casadi_bytes": (out / f"{source.stem}.casadi").stat().st_size,
                "instructions": functions, "standard": len(manifest["parameters"]["names"]),
                "base": len(manifest["base_parameters"]["names"]), "joints": len(manifest["coordinates"]) - 3}


def kernels_against_pinocchio(name: str) -> dict:
    case = Case(name)
    rob = case.rob
    rng = np.random.default_rng(7)
    pr, p, _ = case.sample(rng)
    q = case.random_q(rng)
    n = rob.dims.quasi_velocities
    zd, zr, zrr = rng.normal(size=(3, n))
    K = pr.quasi_velocity_map()
    qp, v, a = pr.configuration(q, np.zeros(2)), K @ zd, K @ zrr
    frame = pr.model.getFrameId(case.gripper)
    model, data = pr.model, pr.data
    pairs = {
        "M1 / crba": (lambda: rob.M1(q, p), lambda: pin.crba(model, data, qp), ("M1", [q, p])),
        "C1 / rnea": (lambda: rob.C1(q, zd, p), lambda: pin.rnea(model, data, qp, v, a), ("C1", [q, zd, p])),
        "Y / computeJointTorqueRegressor": (lambda: rob.Y(q, zd, zr, zrr),
                                            lambda: pin.computeJointTorqueRegressor(model, data, qp, v, a),
                                            ("Y", [q, zd, zr, zrr])),
        "gripper_jacobian / computeFrameJacobian": (
            lambda: rob.gripper_jacobian(q),
            lambda: pin.computeFrameJacobian(model, data, qp, frame, pin.LOCAL_WORLD_ALIGNED),
            ("gripper_jacobian", [q])),
    }
    out = {}
    for label, (ours, theirs, (kernel, args)) in pairs.items():
        python, pinocchio = (python_call_time(call)["median"] for call in (ours, theirs))
        c = time_in_c(rob.library, f"{rob.name}_{kernel}", args)
        out[label] = {"python_us": python * 1e6, "pinocchio_us": pinocchio * 1e6, "ratio": python / pinocchio,
                      "in_c_us": c["median_ns"] / 1e3,
                      "n_instructions": rob.manifest["functions"][f"{rob.name}_{kernel}"]["n_instructions"]}
    return out


def tiago_with(joints: int, folder: Path) -> Path:
    """TIAGo's robot file with ``joints`` free joints: the torso and the first arm joints."""
    locked = {"head_1_joint": 0.0, "head_2_joint": 0.0, **{j: 0.0 for j in ARM[joints - 1:]}}
    text = (ROBOTS / "tiago.toml").read_text().replace('name = "tiago"', f'name = "tiago_{joints}"')
    text = re.sub(r"locked = \{.*\}", "locked = { " + ", ".join(f"{k} = {v}" for k, v in locked.items()) + " }", text)
    for joint in ARM[joints - 1:]:            # a locked joint has no armature
        text = re.sub(rf"^{joint} = .*\n", "", text, flags=re.M)
    path = folder / f"tiago_{joints}.toml"
    path.write_text(text)
    return path


def bench_urdf() -> dict:
    report = {"generation": {}, "kernels": {}, "scaling": {}}
    for name in (*ROBOT_FILES, "paper"):
        print(f"  cold generation of {name} ...", flush=True)
        report["generation"][name] = cold_generation(ROBOTS / f"{name}.toml")
    for name in ROBOT_FILES:
        print(f"  kernels of {name} against Pinocchio ...", flush=True)
        report["kernels"][name] = kernels_against_pinocchio(name)
    with tempfile.TemporaryDirectory() as tmp:
        for joints in (2, 4, 6, 7, 8):
            print(f"  TIAGo with {joints} joints ...", flush=True)
            report["scaling"][joints] = cold_generation(tiago_with(joints, Path(tmp)))
    return report


def _generations(title: str, rows: dict[str, dict]) -> None:
    print(f"\n== {title} ==")
    print(f"  {'':<20} {'π→b':>8} {'wall':>7} {'peak MB':>8} {'derive':>7} {'base':>6} {'funcs':>6} {'gcc':>6} "
          f"{'C MB':>6} {'.casadi MB':>10}   instructions M1 / C1 / C / Y / all")
    for label, g in rows.items():
        s, i = g["stages_s"], g["instructions"]
        print(f"  {label:<20} {g['standard']:>4}→{g['base']:<3} {g['wall_s']:>6.1f}s {g['peak_rss_mb']:>8.0f} "
              f"{s['derivation']:>6.2f}s {s['base parameters']:>5.2f}s {s['function construction']:>5.2f}s "
              f"{s['compilation']:>5.1f}s {g['c_bytes'] / 1e6:>6.2f} {g['casadi_bytes'] / 1e6:>10.2f}   "
              f"{i['M1']} / {i['C1']} / {i['C']} / {i['Y']} / {sum(i.values())}")


def print_urdf(r: dict) -> None:
    _generations("10. URDF robots: cold `python -m modelgen generate` (fresh folder and library cache)",
                 {f"{name} ({g['joints']} j, ≤ {TARGETS_S[name]:.0f} s)": g for name, g in r["generation"].items()})
    print("\n== 10. compiled kernels from Python against Pinocchio from Python (median µs per call) ==")
    for name, kernels in r["kernels"].items():
        print(f"  {name}")
        for label, k in kernels.items():
            print(f"    {label:<42} {k['python_us']:>7.2f} vs {k['pinocchio_us']:>7.2f}  ratio {k['ratio']:>5.2f}   "
                  f"in C {k['in_c_us']:>6.2f} µs ({k['n_instructions']} instructions)")
    _generations("10. growth with the number of joints (TIAGo, the rest of the arm locked)",
                 {f"{joints} joints": g for joints, g in r["scaling"].items()})


if __name__ == "__main__":
    result = bench_urdf()
    print_urdf(result)
    out = PROJECT / "results" / "bench_urdf.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"\nwritten {out}")
