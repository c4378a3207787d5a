"""Where a Verlet rebuild spends its time, and what skin pays.

On the two-decade system of ``packing_multiscale.py`` (radii 1–100 µm), after ``--warm``
integration steps from the random start, it times (medians of ``--repeats``, spheres in
spatial order as the engine keeps them): one list build by phase (levels, cell keys,
counting sort, search, list assembly with the cross-level mirror), with the cost-based scan
plan and with the classic plan (fine spheres scan every coarser level), one force
evaluation and one kick-drift step; a rebuild is reported in force evaluations; with
``--baseline COMMIT`` also the build of that commit's ``packing/neighbours.py``. With
``--skins`` it also runs ``--steps`` steps from the same start with each skin at the same
displacement cap (0.1 µm) and attraction range (1 µm; a skin below it is refused, as the
list would not hold the attraction partners), so the dynamics are the same and only the
list changes: wall and CPU time per step (CPU time, summed over threads, is the
steadier figure on a shared machine), rebuilds, pairs per sphere (runs interleaved).
Prints JSON. Usage::

    NUMBA_NUM_THREADS=2 python benchmarks/packing_rebuild.py [--n 100000 1000000]
        [--skins 1 2 3 4] [--steps 300] [--baseline a7e1794]
"""
import argparse
import importlib
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import packing
from packing import kernels, neighbours
from packing_multiscale import config

SKIN = 1.0
CAP = 0.1  # µm per step
ATTRACTION = 1.0  # µm


def median_time(fn, repeats):
    """Median wall time of ``fn()`` and the last result."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def load_baseline(commit):
    """``packing/neighbours.py`` and ``_kernels.py`` of an earlier commit, importable side by
    side with the current ones (as the package ``packing_baseline``)."""
    folder = Path(tempfile.mkdtemp()) / "packing_baseline"
    folder.mkdir()
    (folder / "__init__.py").write_text("")
    for name in ("neighbours.py", "_kernels.py"):
        (folder / name).write_text(subprocess.run(
            ["git", "show", f"{commit}:packing/{name}"], capture_output=True, text=True,
            check=True).stdout)
    sys.path.insert(0, str(folder.parent))
    return importlib.import_module("packing_baseline.neighbours")


def finer_side_plan(radius, level_of, width, ncell, level_rmax, skin):
    """The classic hierarchical-grid plan: each level scans itself and every coarser one."""
    occupied = np.bincount(level_of, minlength=len(level_rmax)) > 0
    return np.triu(occupied[:, None] & occupied[None, :])


def phases(n, warm, repeats, baseline=None):
    p = packing.run(config(n, 0.55, warm))
    box, periodic = p.box, np.asarray(p.periodic)
    order = neighbours.spatial_order(p.center, p.radius, box, periodic, SKIN)
    x, r = p.center[order].copy(), p.radius[order].copy()
    out = {"n": n, "warm_steps": warm}
    cost_plan = neighbours.scan_plan
    for name, plan in (("cost_plan", cost_plan), ("finer_side_plan", finer_side_plan)):
        neighbours.scan_plan = plan
        try:
            nl = neighbours.build(x, r, box, periodic, SKIN)
            runs = []
            for _ in range(repeats):
                timings = {}
                neighbours.build(x, r, box, periodic, SKIN, capacity_hint=nl.own_counts,
                                 timings=timings)
                runs.append(timings)
        finally:
            neighbours.scan_plan = cost_plan
        out[name] = {k: float(np.median([t[k] for t in runs])) for k in runs[0]}
        out[name]["total"] = float(np.median([sum(v for k, v in t.items()
                                                   if k != "search_passes") for t in runs]))
    if baseline is not None:
        old = baseline.build(x, r, box, periodic, SKIN)
        baseline.build(x, r, box, periodic, SKIN, capacity_hint=old.own_counts)  # compiles
        out["baseline_total"], _ = median_time(lambda: baseline.build(
            x, r, box, periodic, SKIN, capacity_hint=old.own_counts), repeats)
        assert old.nbr.size == nl.nbr.size  # the same pairs, in another order
    out["pairs_per_sphere"] = nl.nbr.size / n
    out["levels"] = nl.n_levels
    typ = np.zeros(n, np.int32)
    f, max_sigma = np.zeros((n, 3)), np.zeros(n)
    converged, force_free = np.zeros(n, bool), np.zeros(n, bool)
    out["forces"], _ = median_time(lambda: kernels.forces(
        x, r, typ, np.array([0.02]), np.array([1.0]), np.array([True]), nl.start, nl.nbr, box,
        periodic, 0, ATTRACTION, 0.0, 0.2, f, max_sigma, converged, force_free), repeats)
    x_moved, v = x.copy(), np.zeros((n, 3))
    out["kick_drift"], _ = median_time(lambda: kernels.kick_drift(
        x_moved, v, f, 1.0 / r ** 2, np.ones(n, np.uint8), 0.01, 0.5, CAP, box, periodic, x,
        np.empty(n)),
        repeats)
    for name in ("cost_plan", "finer_side_plan"):
        out[name]["in_force_evaluations"] = out[name]["total"] / out["forces"]
    if baseline is not None:
        out["baseline_in_force_evaluations"] = out["baseline_total"] / out["forces"]
    return out


def skin_sweep(n, skins, steps, repeats):
    """Same dynamics (cap, attraction), different skins: cost per step and rebuilds."""
    results = {f"{s:g}": [] for s in skins}
    for _ in range(repeats):
        for skin in skins:  # interleaved, so that machine load hits every skin alike
            cfg = config(n, 0.55, steps, skin=skin, until="max_steps",
                         max_displacement=CAP / skin, attraction_range=ATTRACTION)
            t0, c0 = time.perf_counter(), time.process_time()
            p = packing.run(cfg)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            stage = p.config["run"]["stages"][0]
            nl = neighbours.build(p.center, p.radius, p.box, p.periodic, skin)
            results[f"{skin:g}"].append({
                "s_per_sphere_step": wall / (n * steps),
                "cpu_s_per_sphere_step": cpu / (n * steps), "rebuilds": stage["rebuilds"],
                "steps_per_rebuild": steps / stage["rebuilds"],
                "pairs_per_sphere": nl.nbr.size / n,
                "converged_fraction": stage["converged_fraction"]})
    return {skin: {k: float(np.median([r[k] for r in runs])) for k in runs[0]}
            for skin, runs in results.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, nargs="+", default=[100000])
    ap.add_argument("--warm", type=int, default=50, help="steps before timing the phases")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--skins", type=float, nargs="*", default=[])
    ap.add_argument("--steps", type=int, default=300, help="steps per skin-sweep run")
    ap.add_argument("--sweep-repeats", type=int, default=3)
    ap.add_argument("--baseline", help="also time the list build of this git commit")
    args = ap.parse_args()
    packing.run(config(12000, 0.55, 2))  # compile outside the timing
    baseline = load_baseline(args.baseline) if args.baseline else None
    out = {"benchmark": "packing_rebuild", "baseline": args.baseline,
           "phases": [phases(n, args.warm, args.repeats, baseline) for n in args.n]}
    if args.skins:
        out["skin_sweep"] = {"n": args.n[0], "steps": args.steps, "cap_um": CAP,
                             "results": skin_sweep(args.n[0], args.skins, args.steps,
                                                   args.sweep_repeats)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
