"""What the last unconverged spheres of the 10^6 benchmark's system are, at a smaller N.

    OMP_WAIT_POLICY=passive NUMBA_NUM_THREADS=2 python benchmarks/packing_tail.py
        [--n 100000] [--every 500] [--attraction-range 1]

The system of ``packing_million.py`` (skin 3 µm, cap 0.1 µm) run to convergence; every
``--every`` steps, once at most 1 % of the spheres are unconverged, one JSON line counts
them by kind: overlapping beyond σ_max (and of those, with an own violation, against
walls or partners at least as large), isolated (touching nobody), being shrunk by the
radius aid, grains. The last line gives the steps and wall seconds of the run.
"""
import argparse
import json
import time

import numpy as np

import packing
from packing.stage import unconverged_counts
from packing_million import million_config


def tail_counts(stage) -> dict:
    """The unconverged spheres of a running stage, by kind (the diagnosis's counts,
    :func:`packing.stage.unconverged_counts`, plus the radius aid's view of them)."""
    s = stage.state
    counts = unconverged_counts(stage.comm, s, stage.sigma_max_t, stage.require_contact_t,
                                stage.stage.params.contact_tolerance, len(stage.cfg.types))
    unconverged = ~s.converged
    return {"step": stage.first_step + stage.step, "unconverged": int(counts[1].sum()),
            "overlapping": int(counts[2].sum()),
            "own_violation": int((unconverged
                                  & (s.own_sigma > stage.sigma_max_t[s.typ])).sum()),
            "isolated": int(counts[3].sum()),
            "shrinking": int((unconverged & stage.shrinking).sum()),
            "grains": int(counts[1, 0])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100000)
    ap.add_argument("--every", type=int, default=500)
    ap.add_argument("--attraction-range", type=float, default=1.0,
                    help="µm (the engine's default is the skin, 3 µm here)")
    args = ap.parse_args()
    cfg = million_config(args.n, 0.55, 3.0, 60000, attraction_range=args.attraction_range)

    def observe(stage):
        if (stage.first_step + stage.step) % args.every:
            return
        n_unconverged = np.count_nonzero(~stage.state.converged)
        if 0 < n_unconverged <= 0.01 * stage.state.r.size:
            print(json.dumps(tail_counts(stage)), flush=True)

    start = time.perf_counter()
    p = packing.run(cfg, observe=observe)
    print(json.dumps({"steps": p.steps, "converged": p.converged,
                      "seconds": time.perf_counter() - start}))


if __name__ == "__main__":
    main()
