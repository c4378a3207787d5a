"""Benchmark 4: throughput side by side with LAMMPS (granular Hooke), same N, skin, steps.

Both codes start from the same random placement of N monodisperse spheres (r = 1 µm) at
solid fraction 0.60 in a periodic box and integrate the same number of steps with the same
Verlet skin, the same displacement cap per step and a rebuild check every step
(LAMMPS: ``pair_style gran/hooke``, ``fix nve/limit``, ``neigh_modify delay 0 every 1 check
yes``). Serial LAMMPS (one process) is compared with our engine at NUMBA_NUM_THREADS=1
(per core). Reports sphere-updates per second for each, medians over ``--repeats``
alternating runs, and their ratio. Needs the Debian package ``lammps`` (binary ``lmp``).
Usage::

    NUMBA_NUM_THREADS=1 python benchmarks/packing_lammps.py [--n 100000] [--steps 500]
"""
import argparse
import json
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import packing
from packing import engine

SKIN = 0.3


def config(n, steps, phi=0.60):
    side = (n * 4 / 3 * np.pi / phi) ** (1 / 3)
    return {"box": [side] * 3, "seed": 1,
            "types": {"spheres": {"count": n, "radius": 1.0, "sigma_max": 0.01}},
            "neighbour": {"skin": SKIN},
            "engine": {"max_steps": steps, "until": "max_steps", "history_every": 1000}}


def write_lammps_inputs(cfg, steps, folder: Path, dt: float, cap: float):
    pc = packing.PackingConfig.from_mapping(cfg)
    state, _ = engine.initial_state(pc, np.random.default_rng(pc.seed))  # nothing inserted
    side = pc.box[0]
    density = 1.0 / (4 / 3 * np.pi)  # mass 1, as our "area" rule gives for r = 1
    with open(folder / "spheres.data", "w") as fh:
        fh.write(f"spheres\n\n{len(state.r)} atoms\n1 atom types\n\n")
        fh.write(f"0 {side} xlo xhi\n0 {side} ylo yhi\n0 {side} zlo zhi\n\nAtoms # sphere\n\n")
        for i, (x, r) in enumerate(zip(state.x, state.r)):
            fh.write(f"{i + 1} 1 {2 * r} {density} {x[0]} {x[1]} {x[2]}\n")
    (folder / "in.spheres").write_text(f"""units lj
atom_style sphere
boundary p p p
comm_modify vel yes
read_data spheres.data
pair_style gran/hooke 2.0 NULL 0.5 NULL 0.0 0
pair_coeff * *
neighbor {SKIN} bin
neigh_modify delay 0 every 1 check yes
fix 1 all nve/limit {cap}
timestep {dt}
thermo {steps}
run {steps}
""")


def run_lammps(folder: Path, binary: str) -> float:
    out = subprocess.run([binary, "-in", "in.spheres", "-log", "none"], cwd=folder,
                         capture_output=True, text=True, check=True,
                         env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}).stdout
    return float(re.search(r"Loop time of ([0-9.eE+-]+) on 1 procs", out).group(1))


def run_ours(cfg) -> float:
    t0 = time.perf_counter()
    packing.run(cfg)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100000)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    binary = shutil.which("lmp") or shutil.which("lmp_serial")
    if binary is None:
        raise SystemExit("LAMMPS not found: apt-get install -y lammps")
    cfg = config(args.n, args.steps)
    probe = packing.run(config(args.n, 1))  # also compiles outside the timing
    stage = probe.config["run"]["stages"][0]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_lammps_inputs(cfg, args.steps, folder, stage["dt"], stage["displacement_cap"])
        ours, theirs = [], []
        for _ in range(args.repeats):
            theirs.append(run_lammps(folder, binary))
            ours.append(run_ours(cfg))
    updates = args.n * args.steps
    result = {"benchmark": "packing_lammps", "n": args.n, "steps": args.steps,
              "skin": SKIN, "lammps": binary, "ours_seconds": ours, "lammps_seconds": theirs,
              "ours_updates_per_s": updates / float(np.median(ours)),
              "lammps_updates_per_s": updates / float(np.median(theirs))}
    result["ratio_ours_over_lammps"] = result["ours_updates_per_s"] / result["lammps_updates_per_s"]
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
