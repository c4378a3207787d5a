"""Cost of one packing step, this tree beside other checkouts (e.g. to find a slowdown).

    OMP_WAIT_POLICY=passive NUMBA_NUM_THREADS=2 python benchmarks/packing_step_cost.py
        [--baseline DIR ...] [--n 100000] [--steps 400] [--repeats 2]

The system of ``packing_multiscale.py`` (2 % grains r^-3 on [20, 100] µm, fines r^-3 on
[1, 5] µm, random start at nominal solid fraction 0.55, skin 3 µm, displacement cap
0.1 µm, attraction range 1 µm, radius changes ≤ 5 %) run for ``--steps`` steps, and for 1
step (the start, inserting the spheres, which is subtracted), each in a fresh process, the
trees alternating so that all see the same load. Every tree's kernels are compiled on a
small system first. Prints JSON: per tree the wall and CPU seconds per step of each run and
their medians.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

try:
    from benchmarks import side_by_side
except ImportError:  # run as a script from benchmarks/
    import side_by_side


def _run(n: int, steps: int) -> tuple[float, float]:
    import packing
    from packing_multiscale import config
    cfg = config(n, 0.55, steps, skin=3.0, max_displacement=0.1 / 3.0, attraction_range=1.0)
    cfg["accept_unconverged"] = True          # a short run ends unconverged by design
    start, start_cpu = time.perf_counter(), time.process_time()
    try:
        packing.run(cfg)
    except Exception as error:                # an older tree without accept_unconverged
        if "accept_unconverged" not in str(error):
            raise
        del cfg["accept_unconverged"]
        start, start_cpu = time.perf_counter(), time.process_time()
        packing.run(cfg)
    return time.perf_counter() - start, time.process_time() - start_cpu


def child(n: int, steps: int) -> dict:
    """In a fresh process with one tree's code: compile, then time 1 and ``steps`` steps."""
    _run(12000, 5)
    wall_1, cpu_1 = _run(n, 1)
    wall, cpu = _run(n, steps)
    return {"s_per_step": (wall - wall_1) / (steps - 1),
            "cpu_s_per_step": (cpu - cpu_1) / (steps - 1)}


def main() -> None:
    parser = side_by_side.parser(__doc__.splitlines()[0], repeats=2)
    parser.add_argument("--n", type=int, default=100000)
    parser.add_argument("--steps", type=int, default=400)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.n, args.steps)))
        return
    runs = side_by_side.alternating_runs(__file__, side_by_side.trees_of(args.baseline),
                                         ["--n", args.n, "--steps", args.steps], args.repeats)
    print(json.dumps({"n": args.n, "steps": args.steps, "load_after": os.getloadavg(),
                      **{name: {"runs": r,
                                "median_s_per_step": float(np.median([x["s_per_step"]
                                                                      for x in r]))}
                         for name, r in runs.items()}}, indent=1))


if __name__ == "__main__":
    main()
