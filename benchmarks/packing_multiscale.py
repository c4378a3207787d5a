"""Benchmarks 2 and 5: radii over two decades (1–100 µm), N = 10^5 (or more).

Large grains (power law r^-3 on [20, 100] µm, 2 % of the spheres, mass ∝ r) and fines
(power law r^-3 on [1, 5] µm, area mass rule), placed at random at solid fraction
``--phi`` in a periodic box; one stage until convergence (bounded radius changes ≤ 5 %
for wedged spheres). Prints JSON: convergence, steps, wall time, max overlap, solid
fraction, rattlers, size report, peak memory, cost per sphere-step. ``--max-steps`` caps
the run (for N = 10^6 on a shared machine: measure the cost per step and the convergence
progress instead of monopolising it). Usage::

    NUMBA_NUM_THREADS=2 python benchmarks/packing_multiscale.py [--n 100000] [--max-steps M]
"""
import argparse
import json
import resource
import sys
import time

import packing
from packing.distributions import Power

GRAINS = Power(-3.0, 20.0, 100.0)
FINES = Power(-3.0, 1.0, 5.0)


def config(n, phi, max_steps, seed=1, grain_share=0.02, skin=1.0, sigma_max=(0.05, 0.02),
           **engine):
    """The benchmark's packing config (``sigma_max``: of the grains and the fines);
    ``engine`` keys override the engine defaults."""
    n_grains = int(round(grain_share * n))
    n_fines = n - n_grains
    volume = n_grains * GRAINS.mean_volume() + n_fines * FINES.mean_volume()
    side = (volume / phi) ** (1 / 3)
    return {"box": [side] * 3, "seed": seed,
            "types": {"grains": {"count": n_grains, "radius": GRAINS.to_dict(),
                                 "sigma_max": sigma_max[0], "mass": "linear"},
                      "fines": {"count": n_fines, "radius": FINES.to_dict(),
                                "sigma_max": sigma_max[1]}},
            "neighbour": {"skin": skin},
            "engine": {"max_steps": max_steps, "radius_rate": 1e-4, "radius_bound": 0.05,
                       "history_every": 100, **engine}}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=100000)
    ap.add_argument("--phi", type=float, default=0.55)
    ap.add_argument("--max-steps", type=int, default=100000)
    ap.add_argument("--progress", action="store_true", help="progress lines on stderr")
    args = ap.parse_args()
    packing.run(config(12000, args.phi, 2))  # compile outside the timing
    t0 = time.perf_counter()
    p = packing.run(config(args.n, args.phi, args.max_steps),
                    progress_stream=sys.stderr if args.progress else None, log_interval=30)
    wall = time.perf_counter() - t0
    info = p.config["run"]
    hist = p.history["main"]
    print(json.dumps({
        "benchmark": "packing_multiscale", "n": p.n, "phi_initial": args.phi,
        "converged": p.converged, "termination": info["stages"][0]["termination"],
        "steps": p.steps, "seconds": wall, "s_per_sphere_step": wall / (p.n * max(p.steps, 1)),
        "converged_fraction": info["stages"][0]["converged_fraction"],
        "max_overlap": info["max_overlap"], "solid_fraction": info["solid_fraction"],
        "rattlers": info["rattlers"], "rebuilds": info["stages"][0]["rebuilds"],
        "grid_levels": info["stages"][0]["grid_levels"], "size_report": info["size_report"],
        "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20,
        "converged_fraction_history": [[int(s), float(c)] for s, c in
                                       zip(hist["step"][::20], hist["converged_fraction"][::20])],
    }, indent=1))


if __name__ == "__main__":
    main()
