"""The two painters of the local thickness side by side, and the one each image gets.

    NUMBA_NUM_THREADS=2 python benchmarks/analysis_thickness_painters.py [--n 256]
        [--repeats 3] [--images 8:0.35 24:0.35 40:0.5]

Images: periodic Boolean models (``analysis_common.overlapping_spheres``, solid ball radius
and porosity per ``--images`` entry, n³) and the shipped Berea sample (200³). On each, the
local thickness is timed with each painter in alternation
(``local_thickness(painter="maximum")``: every ball's voxels written, keeping the maximum;
``painter="descending"``: balls in decreasing radius with next-unpainted pointers; medians
of ``--repeats`` after one untimed call of each; the distance transform and the ridge,
the same for both, are in the times), checked equal, and set beside the two cost
estimates of ``analysis.poresize.painting_costs`` (writes Σ 4/3 π r³ and lookups Σ π r²
+ voxels / ROW_COST) and the painter it picks. Prints one JSON line per image and writes
benchmarks/out/analysis_thickness_painters.json.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (0, 1)]
from analysis import local_thickness, poresize  # noqa: E402
from analysis_common import OUT, berea_pore, overlapping_spheres  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--images", nargs="+", default=["8:0.35", "24:0.35", "40:0.5"],
                        help="solid ball radius (voxels):porosity of each Boolean model")
    args = parser.parse_args()
    images = {}
    for entry in args.images:
        radius, porosity = (float(v) for v in entry.split(":"))
        images[f"boolean_{args.n}^3_r{radius:g}_p{porosity:g}"] = (
            overlapping_spheres(args.n, radius, porosity, seed=11), np.ones(3, bool))
    images["berea_200^3"] = (berea_pore(), np.zeros(3, bool))
    report = {"numba_threads": os.environ.get("NUMBA_NUM_THREADS", "default"),
              "repeats": args.repeats, "row_cost": poresize.ROW_COST,
              "load_average_before": os.getloadavg(), "images": {}}
    for name, (pore, periodic) in images.items():
        radius_sq = poresize.distance_ridge(pore, periodic)[1]
        calls = {painter: partial(local_thickness, pore, periodic=periodic, painter=painter)
                 for painter in ("maximum", "descending")}
        outputs = {key: fn() for key, fn in calls.items()}      # compiles, warms up
        times = {key: [] for key in calls}
        for _ in range(args.repeats):
            for key, fn in calls.items():
                start = time.perf_counter()
                fn()
                times[key].append(time.perf_counter() - start)
        r2 = radius_sq.astype(np.float64)
        writes, lookups = poresize.painting_costs(radius_sq, pore.size)
        entry = {
            "porosity": float(pore.mean()), "ridge_balls": int(radius_sq.size),
            "largest_ridge_radius": float(np.sqrt(r2.max())),
            "mean_ridge_radius": float(np.sqrt(r2).mean()),
            "identical": bool(np.array_equal(outputs["maximum"], outputs["descending"])),
            "median_s": {key: statistics.median(v) for key, v in times.items()},
            "all_s": times,
            "estimate_writes": writes, "estimate_lookups": lookups,
            "picked": poresize.painter_for(radius_sq, pore.size)}
        medians = entry["median_s"]
        entry["faster"] = min(medians, key=medians.get)
        entry["maximum_over_descending"] = medians["maximum"] / medians["descending"]
        entry["writes_over_lookups"] = entry["estimate_writes"] / entry["estimate_lookups"]
        report["images"][name] = entry
        print(name, json.dumps({k: v for k, v in entry.items() if k != "all_s"}),
              file=sys.stderr, flush=True)
    report["load_average_after"] = os.getloadavg()
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "analysis_thickness_painters.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
