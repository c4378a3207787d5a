"""The blockwise pore-size distribution (both passes), this tree beside another checkout.

    NUMBA_NUM_THREADS=2 python benchmarks/analysis_blockwise_psd.py --baseline DIR
        [--n 320] [--block 128] [--repeats 3]

A periodic n³ Boolean model of balls (r = 8 voxels, porosity 0.35, voxelized here) is
analysed by ``analysis.blockwise.blockwise_psd`` in blocks of ``--block`` voxels, each run
in a fresh process (kernels compiled on a small image first, outside the timing), the two
trees alternating so that both see the same load. Prints JSON: per tree ("this", and the
baseline by its folder name) the wall and CPU seconds of each run, their medians and the
mean local thickness (which must agree); also written to
benchmarks/out/analysis_blockwise_psd_<n>.json.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

try:
    from benchmarks import side_by_side
except ImportError:  # run as a script from benchmarks/
    import side_by_side

RADIUS, POROSITY = 8.0, 0.35
OUT = Path(__file__).resolve().parent / "out"


def run(n: int, block: int) -> dict:
    """Time one blockwise PSD of the n³ Boolean model with the code on ``sys.path``."""
    from analysis.blocks import ArraySource
    from analysis.blockwise import blockwise_psd
    from voxelize import voxelize
    rng = np.random.default_rng(3)
    centres = rng.random((rng.poisson(-np.log(POROSITY) / (4 / 3 * np.pi * RADIUS**3) * n**3),
                          3)) * n
    labels = voxelize(centres, np.full(len(centres), RADIUS), np.full(3, float(n)), 1.0)
    blockwise_psd(ArraySource(labels[:40, :40, :40].copy(), periodic=True), 16, periodic=True)
    start, start_cpu = time.perf_counter(), time.process_time()
    result = blockwise_psd(ArraySource(labels, periodic=True), block, periodic=True)
    counts = result.thickness_counts
    return {"wall_s": time.perf_counter() - start, "cpu_s": time.process_time() - start_cpu,
            "mean_thickness": float(np.sum(result.thickness_values * counts) / counts.sum())}


def main() -> None:
    parser = side_by_side.parser(__doc__.splitlines()[0], repeats=3)
    parser.add_argument("--n", type=int, default=320)
    parser.add_argument("--block", type=int, default=128)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(run(args.n, args.block)))
        return
    if len(args.baseline) != 1:
        parser.error("--baseline: one checkout of the code to compare with")
    trees = side_by_side.trees_of(args.baseline)
    runs = side_by_side.alternating_runs(__file__, trees, ["--n", args.n, "--block", args.block],
                                         args.repeats)
    report = {"n": args.n, "block": args.block, "load_after": os.getloadavg(),
              **{name: {"runs": r, "median_wall_s": float(np.median([x["wall_s"] for x in r])),
                        "median_cpu_s": float(np.median([x["cpu_s"] for x in r]))}
                 for name, r in runs.items()}}
    baseline = list(trees)[1]
    report["speedup_wall"] = report[baseline]["median_wall_s"] / report["this"]["median_wall_s"]
    print(json.dumps(report, indent=1))
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"analysis_blockwise_psd_{args.n}.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
