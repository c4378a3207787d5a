"""Benchmark 3: voxelizer throughput on this machine, beside its memory-write bandwidth.

Prints JSON. Everything is measured in the same run, as medians of several repeats:

* memory-write bandwidth: ``np.ndarray.fill`` and ``np.copyto`` (one thread) and a numba
  ``prange`` fill (all numba threads) into a buffer the size of the image;
* rasterization alone (labels into a preallocated buffer, no file);
* the compression+write alone (h5py writing the finished labels with the image filter);
* the chunks compressed in parallel and stored with ``write_direct_chunk``
  (``voxelize.io.ImageWriter``) from the same finished labels;
* the whole blockwise pipeline, ``voxelize_to_file``: rasterize, compress, write to /tmp
  (its voxel pass; the continuum fraction is computed too, but not timed), with LZ4 and no
  x-fastest view (the fast setting) and with the defaults (gzip level 1 and the view);
* the in-memory ``voxelize`` of 2·10⁴ spheres of the two-decade packing into 512³ voxels.

With ``--baseline DIR`` (a checkout of other code, e.g. a worktree of the main branch) the
pipeline, the rasterization alone and the in-memory case also run on that code, each
repeat in a fresh process, alternating with this tree's, so both see the same load.

Each rate is given per wall second and per CPU second of this process (all threads): the
machine is shared, so the CPU-based rate times 2 cores estimates the rate alone on 2 cores.

Run: ``NUMBA_NUM_THREADS=2 python benchmarks/voxelize_throughput.py [--edge 1024] [--repeats 3]
[--baseline DIR]``
"""
import argparse
import functools
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
from numba import get_num_threads

from voxelize import voxelize, voxelize_to_file
from voxelize.core import prepare
from voxelize.io import ImageWriter, chunk_shape, compression

#: The voxelizer's speed goal is measured with the fastest filter and no x-fastest view
#: (the defaults, gzip and the view, cost more: docs/voxelize.md, "Compression filter").
FILTER = "lz4"
#: Pipeline settings measured: name -> (filter, x-fastest view).
SETTINGS = {"lz4_no_view": ("lz4", False), "default_gzip_view": ("gzip", True)}
#: The in-memory case: spheres of the two-decade packing, image edge in voxels.
MEMORY_SPHERES, MEMORY_EDGE = 20000, 512
#: Spheres of the two-decade packing per cubic µm (it has 299 525 in a 512 µm box).
PACKING_DENSITY = 299525 / 512.0**3

try:
    from benchmarks._kernels_bandwidth import parallel_fill
    from benchmarks.voxelize_synthetic import two_decade_packing
except ImportError:  # run as a script from benchmarks/
    from _kernels_bandwidth import parallel_fill
    from voxelize_synthetic import two_decade_packing


def _rates(work, count, repeats):
    """Median rates of ``work`` over ``repeats`` runs: per wall second and per CPU second.

    The CPU time is this process's, all threads; on a machine shared with other jobs the
    wall rate understates what the code does alone, and ``count / cpu_seconds`` times the
    number of cores it keeps busy is the estimate of that.
    """
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        work()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return {"per_wall_s": count / float(np.median(wall)),
            "per_cpu_s": count / float(np.median(cpu)), "wall_s": wall, "cpu_s": cpu}


def pipeline_once(edge, setting, tmp):
    """Wall and CPU seconds of one ``voxelize_to_file`` voxel pass (``SETTINGS[setting]``)."""
    h = 0.5
    packing = two_decade_packing(box_edge=edge * h)
    name, view = SETTINGS[setting]
    target = Path(tmp) / f"voxelize_bench_{os.getpid()}.h5"
    summary = voxelize_to_file(target, packing.center, packing.radius, packing.box, h,
                               types=packing.type, type_names=packing.type_names,
                               continuum_spacing=2.0, show_progress=False,
                               compression_name=name, xdmf_view=view)
    target.unlink()
    target.with_suffix(".xdmf").unlink()
    return summary.voxel_seconds, summary.voxel_cpu_seconds


def rasterize_once(edge, repeats):
    """Wall and CPU seconds (lists) of rasterizing the whole image into memory."""
    h = 0.5
    packing = two_decade_packing(box_edge=edge * h)
    rasterizer = prepare(packing.center, packing.radius, packing.box, h, types=packing.type)
    buffer = np.empty((edge,) * 3, np.uint8)
    rasterizer.labels((0, 0, 0), (64, 64, 64))  # compile outside the timing
    result = _rates(lambda: rasterizer.labels((0, 0, 0), buffer.shape, out=buffer), 1, repeats)
    return result["wall_s"], result["cpu_s"]


def memory_once(repeats):
    """Wall and CPU seconds (lists) of the in-memory ``voxelize`` of the 2·10⁴-sphere case
    (a box of the two-decade packing holding that many spheres, imaged at 512³)."""
    box_edge = (MEMORY_SPHERES / PACKING_DENSITY) ** (1 / 3)
    packing = two_decade_packing(box_edge=box_edge)
    h = box_edge / MEMORY_EDGE

    def work():
        voxelize(packing.center, packing.radius, packing.box, h, types=packing.type)

    work()  # compile outside the timing
    result = _rates(work, 1, repeats)
    return result["wall_s"], result["cpu_s"], int(packing.n)


def _in_tree(tree, call):
    """Run ``call`` (Python source of a call of this module) with the code of ``tree``, in a
    fresh process; its JSON result."""
    code = (f"import json, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"import voxelize_throughput as b; print(json.dumps(b.{call}))")
    env = dict(os.environ, PYTHONPATH=str(tree))
    done = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, check=True,
                          capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _compared(trees, call, repeats):
    """Per tree: the results of ``call``, run ``repeats`` times, the trees alternating."""
    results = {name: [] for name in trees}
    for _ in range(repeats):
        for name, tree in trees.items():
            results[name].append(_in_tree(tree, call))
            print(f"{name} {call}: {results[name][-1]} (load {os.getloadavg()})",
                  file=sys.stderr, flush=True)
    return results


def _median_rates(count, runs):
    wall, cpu = (float(np.median([r[i] for r in runs])) for i in (0, 1))
    return {"per_wall_s": count / wall, "per_cpu_s": count / cpu,
            "wall_s": [r[0] for r in runs], "cpu_s": [r[1] for r in runs]}


def compare(args, out):
    """The pipeline, rasterization and in-memory case on this tree and ``args.baseline``."""
    trees = {"new": Path(__file__).resolve().parents[1], "baseline": Path(args.baseline)}
    size = args.edge**3
    for setting in SETTINGS:
        runs = _compared(trees, f"pipeline_once({args.edge}, {setting!r}, {args.tmp!r})",
                         args.repeats)
        out[f"pipeline_{setting}"] = {n: _median_rates(size, r) for n, r in runs.items()}
    runs = _compared(trees, f"rasterize_once({args.edge}, 1)", args.repeats)
    out["rasterize_alone"] = {n: _median_rates(size, [(w[0], c[0]) for w, c in r])
                              for n, r in runs.items()}
    runs = _compared(trees, "memory_once(1)", args.repeats)
    out["memory_512"] = {n: _median_rates(MEMORY_EDGE**3, [(w[0], c[0]) for w, c, _ in r])
                         for n, r in runs.items()}
    out["memory_512_spheres"] = runs["new"][0][2]
    out["speedup_new_over_baseline"] = {
        key: {unit: out[key]["new"][unit] / out[key]["baseline"][unit]
              for unit in ("per_wall_s", "per_cpu_s")}
        for key in out if key.startswith(("pipeline_", "rasterize_alone", "memory_512"))
        and isinstance(out[key], dict) and "new" in out[key]}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--edge", type=int, default=1024, help="image edge in voxels")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tmp", default=tempfile.gettempdir())
    parser.add_argument("--baseline", help="checkout of the code to compare with")
    args = parser.parse_args()
    h = 0.5
    packing = two_decade_packing(box_edge=args.edge * h)
    shape = (args.edge,) * 3
    size = int(np.prod(shape))
    out = {"machine": "2-core VM, not idle (other processes running)",
           "numba_threads": get_num_threads(), "shape": shape, "voxel_size_um": h,
           "spheres": int(packing.n), "repeats": args.repeats,
           "load_average_start": os.getloadavg()}

    buffer = np.empty(shape, np.uint8)
    source = np.ones(shape, np.uint8)
    parallel_fill(buffer[:1], 0)
    out["fill_numpy_bytes"] = _rates(lambda: buffer.fill(1), size, 5)
    out["copyto_numpy_bytes"] = _rates(lambda: np.copyto(buffer, source), size, 5)
    out["fill_numba_parallel_bytes"] = _rates(lambda: parallel_fill(buffer, 2), size, 5)
    source = None  # frees the array (the lambdas above share the name: no del)

    rasterizer = prepare(packing.center, packing.radius, packing.box, h, types=packing.type)
    rasterizer.labels((0, 0, 0), (64, 64, 64))  # compile outside the timing
    out["rasterize_voxels"] = _rates(lambda: rasterizer.labels((0, 0, 0), shape, out=buffer),
                                     size, args.repeats)
    out["solid_fraction_voxels"] = float(np.count_nonzero(buffer) / size)

    target = Path(args.tmp) / f"voxelize_bench_{os.getpid()}.h5"

    def write_only():
        with h5py.File(target, "w") as f:
            d = f.create_dataset("image", shape=shape, dtype=np.uint8, chunks=chunk_shape(shape),
                                 **compression(FILTER))
            for i in range(0, shape[0], 64):
                d[i:i + 64] = buffer[i:i + 64]

    out["compress_write_voxels"] = _rates(write_only, size, args.repeats)
    out["compressed_ratio"] = size / target.stat().st_size

    def write_direct(name, view):
        with ImageWriter(target, shape, compression_name=name, view=view) as writer:
            for i in range(0, shape[0], 128):
                writer.write_labels((i, 0, 0), buffer[i:i + 128])
            writer.finish(voxel_size=h)

    for setting, (name, view) in SETTINGS.items():
        out[f"direct_compress_write_{setting}_voxels"] = _rates(
            functools.partial(write_direct, name, view), size, args.repeats)
    target.unlink()
    buffer = None  # frees the image-sized buffer before the pipeline runs

    runs = [pipeline_once(args.edge, "lz4_no_view", args.tmp) for _ in range(args.repeats)]
    out["pipeline_voxels"] = _median_rates(size, runs)
    if args.baseline:
        compare(args, out)
    cores = 2
    pipeline_alone = cores * out["pipeline_voxels"]["per_cpu_s"]
    out["pipeline_estimate_alone_on_2_cores_voxels_per_s"] = pipeline_alone
    out["ratios_per_wall_s"] = {
        "pipeline_over_numpy_fill": out["pipeline_voxels"]["per_wall_s"]
        / out["fill_numpy_bytes"]["per_wall_s"],
        "pipeline_over_parallel_fill": out["pipeline_voxels"]["per_wall_s"]
        / out["fill_numba_parallel_bytes"]["per_wall_s"],
        "rasterize_over_parallel_fill": out["rasterize_voxels"]["per_wall_s"]
        / out["fill_numba_parallel_bytes"]["per_wall_s"]}
    out["ratios_per_cpu_s"] = {
        "pipeline_over_numpy_fill": out["pipeline_voxels"]["per_cpu_s"]
        / out["fill_numpy_bytes"]["per_cpu_s"],
        "rasterize_over_numpy_fill": out["rasterize_voxels"]["per_cpu_s"]
        / out["fill_numpy_bytes"]["per_cpu_s"]}
    out["goal_1e9_voxels_per_s_met_wall"] = bool(out["pipeline_voxels"]["per_wall_s"] >= 1e9)
    out["goal_1e9_voxels_per_s_met_estimate_alone"] = bool(pipeline_alone >= 1e9)
    out["load_average_end"] = os.getloadavg()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
