"""Cost of the checkpoints within a blockwise measure (analysis/blockresume.py).

    NUMBA_NUM_THREADS=2 python benchmarks/analysis_block_checkpoints.py [--n 96] [--block 32]
        [--repeats 5]

(1) One checkpoint write (``write_blocks``, atomic, checksummed) of the states the long
measures keep: S2's pair counts at r_max = 16 voxels (33³ int64) with its pore count, and a
PSD pass's table of distinct distance -> voxel count as the image below gives it; medians of
``--repeats`` writes. (2) Blockwise S2 (r_max = 16 voxels), PSD and types of an n³ periodic
Boolean model of balls (r = 6 voxels, porosity 0.5) in blocks of ``--block``: without
checkpoints (``checkpoint_seconds: null``), at the default interval (60 s: here only at the
end of each pass) and after every block (0); the three interleaved, medians of
``--repeats``, and their ratios to the run without. JSON to
benchmarks/out/analysis_block_checkpoints.json.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (0, 1)]
from analysis import blockwise as bw  # noqa: E402
from analysis.blockresume import MeasureCheckpoint, write_blocks  # noqa: E402
from analysis.blocks import ArraySource  # noqa: E402
from analysis_common import OUT, overlapping_spheres  # noqa: E402

INTERVALS = {"none": None, "default_60s": 60.0, "every_block": 0.0}


def _write_seconds(folder, state, repeats) -> float:
    path = Path(folder) / "state.blocks.h5"
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        write_blocks(path, "key", "bench", 0.0, [("blocks", {"block": [32] * 3}, 1, 27, state)])
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=96)
    p.add_argument("--block", type=int, default=32)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    labels = (~overlapping_spheres(args.n, 6.0, 0.5, seed=3)).astype(np.uint8)
    source = ArraySource(labels, voxel_size=1.0, periodic=True, type_names=["grains"])
    measures = {
        "s2": lambda c: bw.blockwise_s2(source, args.block, True, 16.0, checkpoint=c),
        "psd": lambda c: bw.blockwise_psd(source, args.block, True, 50, 2**30, args.block,
                                          checkpoint=c),
        "types": lambda c: bw.blockwise_types(source, args.block, True, checkpoint=c),
    }
    OUT.mkdir(parents=True, exist_ok=True)
    out = {"n": args.n, "block": args.block, "blocks": len(source.blocks(args.block)),
           "repeats": args.repeats, "load_before": os.getloadavg()}
    with tempfile.TemporaryDirectory(dir=OUT) as folder:
        psd = measures["psd"](None)                 # also compiles the kernels
        measures["s2"](None)
        measures["types"](None)
        states = {"s2_r16": {"counts": np.zeros((33, 33, 33), np.int64), "n_pore": 1},
                  "psd_distance_table": {"values": psd.distance_values,
                                         "counts": psd.distance_counts, "radius": 1.0,
                                         "halo": 8}}
        out["write_seconds"] = {k: _write_seconds(folder, s, args.repeats)
                                for k, s in states.items()}
        out["table_entries"] = int(psd.distance_values.size)
        times = {m: {mode: [] for mode in INTERVALS} for m in measures}
        for _ in range(args.repeats):
            for name, run in measures.items():
                for mode, interval in INTERVALS.items():
                    path = Path(folder) / f"{name}.blocks.h5"
                    path.unlink(missing_ok=True)
                    checkpoint = None if interval is None else MeasureCheckpoint(
                        path, "key", name, interval, progress=None)
                    t0 = time.perf_counter()
                    run(checkpoint)
                    times[name][mode].append(time.perf_counter() - t0)
    out["seconds"] = {m: {mode: statistics.median(t) for mode, t in d.items()}
                      for m, d in times.items()}
    out["seconds_all"] = times
    out["ratio_to_none"] = {m: {mode: d[mode] / d["none"] for mode in d}
                            for m, d in out["seconds"].items()}
    out["load_after"] = os.getloadavg()
    (OUT / "analysis_block_checkpoints.json").write_text(json.dumps(out, indent=1))
    print(json.dumps({k: out[k] for k in ("write_seconds", "table_entries", "seconds",
                                           "ratio_to_none", "load_before", "load_after")},
                     indent=1))
    return out


if __name__ == "__main__":
    main()
