"""The radius aid against no aid, over two decades of radii, and the densest packing.

Heavy lognormal grains (median 30 µm, σ = 0.4, on [18, 100] µm, ``--grain-fraction`` of the
spheres) and power-law fines (r^-3 on [1, 4] µm), σ_max = 0.04 for both, at nominal solid
fraction 0.554 in a periodic box of ``--box`` µm; one stage until convergence. For each
mass rule (``--masses``: ``area`` m ∝ r², ``volume`` m ∝ r³, where grains are heavier and
relax more slowly) and seed, the same config runs with the radius aid off
(``radius_rate: 0``) and on (``radius_rate: 1e-4``, ``radius_bound: 0.05``, the paper's
settings). Prints one JSON line per run (steps, termination, solid fraction, steps the aid was open, per
type volume change, largest and mean radius change, KS distance to the law) and then a JSON
comparison per pair: solid volume kept (on / off), KS difference (on − off) and steps
(on / off). ``--densest`` also runs a ``target_solid_fraction: max`` compaction of a
small monodisperse-ish system (see :func:`densest_config`) and prints its outcome.
Usage::

    NUMBA_NUM_THREADS=1 python benchmarks/packing_radius_aid.py [--box 420]
        [--grain-fraction 0.05] [--masses area volume] [--seeds 1] [--max-steps 40000]
        [--densest]
"""
import argparse
import json
import time

import numpy as np

import packing

AID = {"radius_rate": 1e-4, "radius_bound": 0.05}


def config(box, grain_fraction, mass, seed, max_steps, aid):
    """The two-decade config; ``aid``: radius changes on (paper settings) or off."""
    return {"box": [box] * 3, "seed": seed, "solid_fraction": 0.554,
            "types": {"grains": {"fraction": grain_fraction, "mass": mass, "sigma_max": 0.04,
                                 "radius": {"law": "lognormal", "median": 30.0, "sigma": 0.4,
                                            "min": 18.0, "max": 100.0}},
                      "fines": {"fraction": 1.0 - grain_fraction, "mass": mass,
                                "sigma_max": 0.04,
                                "radius": {"law": "power", "exponent": -3.0, "min": 1.0,
                                           "max": 4.0}}},
            "engine": {"max_steps": max_steps, "history_every": 100,
                       **(AID if aid else {"radius_rate": 0.0})},
            "protocol": [{"name": "pack"}]}


def densest_config(seed):
    """300 spheres, r uniform on [1, 1.4] µm, σ_max 0.02, compacted by radius growth from
    a loose start to the densest converged packing."""
    return {"box": [20, 20, 20], "seed": seed,
            "types": {"s": {"count": 300, "radius": {"law": "uniform", "min": 1.0, "max": 1.4},
                            "sigma_max": 0.02}},
            "engine": {"max_steps": 40000, "stagnation_window": 1500},
            "protocol": [{"name": "densest", "compaction": {
                "target_solid_fraction": "max", "rate": 1e-3, "increment": 0.04,
                "refinements": 3}}]}


def outcome(p, seconds):
    """The figures of one run."""
    run = p.config["run"]
    stage = run["stages"][-1]
    return {"n": p.n, "steps": p.steps, "converged": p.converged,
            "termination": stage["termination"], "solid_fraction": run["solid_fraction"],
            "radius_aid_steps": sum(s["radius_aid_steps"] for s in run["stages"]),
            "size_report": run["size_report"], "warnings": run["warnings"],
            "diagnosis": (run["diagnosis"] or {}).get("text"), "seconds": round(seconds, 1)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--box", type=float, default=420.0)
    ap.add_argument("--grain-fraction", type=float, default=0.05)
    ap.add_argument("--masses", nargs="+", default=["area", "volume"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[1])
    ap.add_argument("--max-steps", type=int, default=40000)
    ap.add_argument("--densest", action="store_true")
    args = ap.parse_args()
    for mass in args.masses:
        for seed in args.seeds:
            runs = {}
            for aid in (False, True):
                t0 = time.perf_counter()
                p = packing.run(config(args.box, args.grain_fraction, mass, seed,
                                       args.max_steps, aid))
                runs[aid] = outcome(p, time.perf_counter() - t0)
                print(json.dumps({"mass": mass, "seed": seed, "aid": aid, **runs[aid]}),
                      flush=True)
            off, on = runs[False], runs[True]
            kept = {name: (1 + on["size_report"][name]["volume_change"])
                    / (1 + off["size_report"][name]["volume_change"])
                    for name in on["size_report"]}
            print(json.dumps({
                "mass": mass, "seed": seed, "volume_kept": kept,
                "ks_difference": {name: on["size_report"][name]["ks_distance"]
                                  - off["size_report"][name]["ks_distance"] for name in kept},
                "steps_ratio": on["steps"] / off["steps"],
                "converged": [off["converged"], on["converged"]]}), flush=True)
    if args.densest:
        for seed in args.seeds:
            t0 = time.perf_counter()
            p = packing.run(densest_config(seed))
            stage = p.config["run"]["stages"][-1]
            print(json.dumps({"densest": stage["densest"]["solid_fraction"],
                              "densest_step": stage["densest"]["step"], "seed": seed,
                              "converged": p.converged, "steps": p.steps,
                              "failed_at": (stage["densest"]["failed"] or {}).get(
                                  "target_solid_fraction"),
                              "mean_radius": float(np.mean(p.radius)),
                              "seconds": round(time.perf_counter() - t0, 1)}), flush=True)


if __name__ == "__main__":
    main()
