"""Local thickness beside PoreSpy 3.2, one run, interleaved calls, medians of repeats.

    NUMBA_NUM_THREADS=2 python benchmarks/analysis_thickness_speed.py [--n 256] [--repeats 5]

Images: the Boolean model of ``analysis_speed.py`` (balls r = 8 voxels, porosity 0.35, n³)
and the shipped Berea sample (200³). Ours with integer radii (PoreSpy's output: checked
voxel for voxel on each image) and with exact radii (the default), PoreSpy's
``local_thickness`` (method 'bf', its default). Calls alternate (ours integer, ours exact,
PoreSpy, ...), so all see the same load from other jobs. Wall and CPU seconds (all threads
of the process) are recorded for each call; the speed-ups are ratios of the medians. One
untimed call of each compiles and warms up first. Prints one JSON object (with the load
average before and after) and writes benchmarks/out/analysis_thickness_speed.json.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import warnings
from functools import partial
from pathlib import Path

import numpy as np
import porespy as ps

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (0, 1)]
from analysis import local_thickness  # noqa: E402
from analysis_common import OUT, berea_pore, overlapping_spheres  # noqa: E402

ps.settings.tqdm["disable"] = True
warnings.filterwarnings("ignore", category=FutureWarning)


def timed(fn) -> tuple[float, float]:
    """Wall and process CPU seconds of one call of ``fn``."""
    wall, cpu = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    load_before = os.getloadavg()
    images = {f"boolean_{args.n}^3": overlapping_spheres(args.n, 8.0, 0.35, seed=11),
              "berea_200^3": berea_pore()}
    report = {"numba_threads": os.environ.get("NUMBA_NUM_THREADS", "default"),
              "porespy": ps.__version__, "repeats": args.repeats, "images": {}}
    for name, pore in images.items():
        calls = {"ours_integer_radii": partial(local_thickness, pore, integer_radii=True),
                 "ours_exact_radii": partial(local_thickness, pore),
                 "porespy": partial(ps.filters.local_thickness, pore)}
        identical = bool(np.array_equal(calls["ours_integer_radii"](), calls["porespy"]()))
        calls["ours_exact_radii"]()
        times = {key: {"wall_s": [], "cpu_s": []} for key in calls}
        for _ in range(args.repeats):
            for key, fn in calls.items():
                wall, cpu = timed(fn)
                times[key]["wall_s"].append(wall)
                times[key]["cpu_s"].append(cpu)
        medians = {key: {kind: statistics.median(values) for kind, values in entry.items()}
                   for key, entry in times.items()}
        peer = medians["porespy"]
        report["images"][name] = {
            "porosity": float(pore.mean()), "integer_radii_identical_to_porespy": identical,
            "median": medians, "all": times,
            "speedup_wall": {key: peer["wall_s"] / m["wall_s"] for key, m in medians.items()
                             if key != "porespy"},
            "speedup_cpu": {key: peer["cpu_s"] / m["cpu_s"] for key, m in medians.items()
                            if key != "porespy"}}
        print(name, json.dumps({k: report["images"][name][k] for k in
                                ("median", "speedup_wall", "speedup_cpu")}),
              file=sys.stderr, flush=True)
    report["load_average_1_5_15_before"] = load_before
    report["load_average_1_5_15_after"] = os.getloadavg()
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "analysis_thickness_speed.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
