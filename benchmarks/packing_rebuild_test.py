"""Rebuild tests side by side on one trajectory: benchmark 5's system (``packing_million``'s
config) at ``--n`` spheres, run to convergence with the engine's rebuild test; after every
step, three rebuild tests are replayed on the same positions and radii, each with its own
virtual build positions, and their rebuilds counted:

- ``old``: largest displacement + largest radius growth > skin / 2 (the earlier test);
- ``new``: the two largest per-sphere closure bounds sum to more than the skin (the
  engine's test, :func:`packing._kernels.largest_two_closures`);
- ``fast``: ``new``, but when it fails only pairs among the fast spheres
  F = {c_i > skin − c_max} can be unlisted and touching: rebuild only if such a pair touches
  now and was not in the (virtual) list, or if |F| > N/4 (a candidate, not in the engine).

The dynamics do not depend on when an exact list is rebuilt (up to rounding and the choice
of attraction partners among listed pairs), so the counts compare the tests on equal
terms. Prints JSON (counts, the steps of each test's rebuilds, a trace every 200 steps:
step, converged fraction, engine rebuilds, old, new, fast, fast-set checks). Usage::

    NUMBA_NUM_THREADS=1 python benchmarks/packing_rebuild_test.py --n 12000 --seed 1
"""
import argparse
import json
import resource
import sys
import time

import numpy as np

import packing
from packing import neighbours
from packing_million import million_config

ap = argparse.ArgumentParser()
ap.add_argument("--n", type=int, default=12000)
ap.add_argument("--skin", type=float, default=3.0)
ap.add_argument("--seed", type=int, default=1)
ap.add_argument("--max-steps", type=int, default=40000)
a = ap.parse_args()


def pair_keys(nl, ids, n_ids):
    n = ids.size
    i = np.repeat(np.arange(n), np.diff(nl.start[:n + 1]))
    j = nl.nbr[:nl.start[n]].astype(np.int64)
    gi, gj = ids[i].astype(np.int64), ids[j].astype(np.int64)
    keep = gi < gj
    return np.unique(gi[keep] * n_ids + gj[keep])


class Virtual:
    def __init__(self, name):
        self.name, self.xb, self.rb, self.count, self.at = name, None, None, 0, []
        self.checks = 0

    def build(self, ids, x, r, box, periodic, skin):
        self.xb[ids], self.rb[ids] = x, r
        if self.name == "fast":
            self.keys = pair_keys(neighbours.build(x, r, box, periodic, skin), ids, self.n_ids)

    def step(self, step, ids, x, r, box, periodic, skin):
        if self.xb is None:
            self.n_ids = int(ids.max()) + 1
            self.xb, self.rb = np.empty((self.n_ids, 3)), np.empty(self.n_ids)
            self.build(ids, x, r, box, periodic, skin)
            return
        d = x - self.xb[ids]
        d = np.where(periodic, d - box * np.round(d / box), d)
        shift = np.sqrt((d * d).sum(axis=1))
        growth = r - self.rb[ids]
        c = shift + growth
        top = np.sort(np.partition(c, -2)[-2:])
        if self.name == "old":
            rebuild = shift.max() + max(growth.max(), 0.0) > 0.5 * skin
        else:
            rebuild = top.sum() > skin
            if rebuild and self.name == "fast":
                fast = np.flatnonzero(c > skin - top[1])
                if fast.size <= ids.size // 4:
                    self.checks += 1
                    nl = neighbours.build(x[fast], r[fast], box, periodic, 0.0)
                    m = fast.size
                    i = np.repeat(np.arange(m), np.diff(nl.start[:m + 1]))
                    j = nl.nbr.astype(np.int64)
                    risky = (i < j) & (c[fast][i] + c[fast][j] > skin)
                    gi, gj = ids[fast][i[risky]], ids[fast][j[risky]]
                    keys = np.minimum(gi, gj).astype(np.int64) * self.n_ids + np.maximum(gi, gj)
                    rebuild = not np.all(np.isin(keys, self.keys))
        if rebuild:
            self.count += 1
            self.at.append(step)
            self.build(ids, x, r, box, periodic, skin)


virtual = {k: Virtual(k) for k in ("old", "new", "fast")}
trace = []


def on_step(stage):
    s = stage.state
    for v in virtual.values():
        v.step(stage.step, s.ids, s.x, s.r, stage.box, stage.periodic, stage.skin)
    if stage.step % 200 == 0:
        trace.append([stage.step, stage.n_converged / stage.n_total, stage.rebuilds]
                     + [v.count for v in virtual.values()] + [virtual["fast"].checks])
        print(json.dumps(trace[-1]), file=sys.stderr, flush=True)


cfg = million_config(a.n, 0.55, a.skin, a.max_steps, attraction_range=1.0)  # as measured
cfg["seed"] = a.seed
t0 = time.perf_counter()
p = packing.run(cfg, observe=on_step)
st = p.config["run"]["stages"][0]
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"n": a.n, "skin": a.skin, "seed": a.seed, "steps": p.steps,
                  "converged": p.converged, "termination": st["termination"],
                  "real_rebuilds": st["rebuilds"],
                  **{f"virtual_{k}": v.count for k, v in virtual.items()},
                  "fast_checks": virtual["fast"].checks,
                  "wall_s": time.perf_counter() - t0, "cpu_s": ru.ru_utime + ru.ru_stime,
                  **{f"{k}_at": v.at for k, v in virtual.items()}, "trace": trace}))
