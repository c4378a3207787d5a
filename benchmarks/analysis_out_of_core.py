"""Out-of-core analysis: peak memory and time per measure on an image larger than the budget.

    NUMBA_NUM_THREADS=2 python benchmarks/analysis_out_of_core.py [--n 512] [--memory 256MiB]
        [--s2-r-max 16] [--no-compare] [--no-alone]

Voxelizes a periodic Boolean model of balls (r = 8 voxels, porosity 0.35) into an n³
``image.h5`` blockwise (the image is never whole in memory), then runs
``python -m analysis`` on it in a fresh process with ``analysis: {memory: <budget>}``: its
in-memory estimate is far above the budget, so it goes block by block. Reported: that
child's peak RSS (``ru_maxrss`` from ``os.wait4``) and the time of each measure (from
``analysis.json``); each measure again alone in a fresh process, its peak RSS beside the
planned bytes and above the baseline (a process that imports and compiles the same
kernels on a small image, then stops), unless ``--no-alone``; and, unless ``--no-compare``, the in-memory run of
the same image (its peak RSS, times, and every scalar compared with the blockwise ones).
JSON to benchmarks/out/analysis_out_of_core_<n>.json.

The command for 2048³ in 8 GiB (the image alone is 8 GiB uncompressed, about 1 GB as LZ4
on disk):

    python benchmarks/analysis_out_of_core.py --n 2048 --memory 8GiB --no-compare --no-alone
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[i]) for i in (0, 1)]
from analysis import AnalysisConfig, memory_estimate  # noqa: E402
from analysis.blockwise import blockwise_estimate  # noqa: E402
from analysis_common import OUT, REPO  # noqa: E402
from voxelize import voxelize_to_file  # noqa: E402

RADIUS, POROSITY = 8.0, 0.35


def voxelize_boolean_image(path, n, seed=11) -> dict:
    """Voxelize a periodic n³ Boolean model of balls (radius 8 voxels, Poisson centres) into
    ``path`` blockwise with :func:`voxelize.voxelize_to_file` (LZ4, no x-fastest view); the
    image is never whole in memory. Returns the porosity, the voxel pass's wall and CPU time
    and this process's peak RSS afterwards."""
    rng = np.random.default_rng(seed)
    count = rng.poisson(-np.log(POROSITY) / (4 / 3 * np.pi * RADIUS**3) * n**3)
    summary = voxelize_to_file(path, rng.random((count, 3)) * n, np.full(count, RADIUS),
                               np.full(3, float(n)), 1.0, type_names=["grains"],
                               compression_name="lz4", xdmf_view=False, continuum_shifts=2,
                               show_progress=False)
    return {"porosity": 1.0 - summary.solid_fraction_voxels, "balls": int(count),
            "voxel_pass_s": summary.voxel_seconds, "voxel_pass_cpu_s": summary.voxel_cpu_seconds,
            "peak_rss_mib_after": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def _run_child(args) -> tuple[float, float]:
    """Run a child process; its wall time (s) and own peak RSS (MiB, ``os.wait4``)."""
    start = time.perf_counter()
    child = subprocess.Popen([sys.executable, *map(str, args)], cwd=REPO)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{args}: exit status {os.waitstatus_to_exitcode(status)}")
    return wall, usage.ru_maxrss / 1024


def run_analysis(image, folder, name, section) -> dict:
    """``python -m analysis`` in a child process; its outputs, wall time and peak RSS."""
    study = folder / f"{name}.json"
    study.write_text(json.dumps({"analysis": section}))
    out_json = folder / f"{name}.out.json"
    wall, peak = _run_child(["-m", "analysis", image, "--config", study, "-o",
                             folder / f"{name}.h5", "--json", out_json, "--quiet"])
    scalars = json.loads(out_json.read_text())
    return {"wall_s": wall, "peak_rss_mib": peak,
            "seconds": {k[8:]: v for k, v in scalars.items() if k.startswith("seconds_")},
            "scalars": {k: v for k, v in scalars.items() if not k.startswith("seconds_")}}


def child(image, measure, section) -> None:
    """In a fresh process: compile the kernels on a small image, then (unless ``measure``
    is 'none', the baseline) run one blockwise measure on ``image``."""
    from analysis.blocks import ArraySource, FileSource
    from analysis.blockwise import analyse_blockwise, chunk_cache_bytes
    config = AnalysisConfig.from_mapping(section)
    small = np.zeros((24, 24, 24), np.uint8)
    small[::3, ::4, ::5] = 1
    analyse_blockwise(ArraySource(small, periodic=True),
                      AnalysisConfig.from_mapping(dict(section, block=8, s2_r_max=2.0)),
                      progress=None)
    if measure != "none":
        with FileSource(image, cache_bytes=chunk_cache_bytes(config.budget_bytes)) as source:
            analyse_blockwise(source, AnalysisConfig.from_mapping(dict(section,
                                                                       measures=[measure])),
                              progress=None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=512)
    parser.add_argument("--memory", default="256MiB")
    parser.add_argument("--s2-r-max", type=float, default=16.0)
    parser.add_argument("--no-compare", action="store_true",
                        help="skip the in-memory run (it needs about 22 B/voxel)")
    parser.add_argument("--no-alone", action="store_true",
                        help="skip running each measure again alone in a fresh process")
    parser.add_argument("--tmp", default=None, help="folder for the image (default: $TMPDIR)")
    parser.add_argument("--child", nargs=2, metavar=("IMAGE", "MEASURE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    section = {"memory": args.memory, "s2_r_max": args.s2_r_max}
    if args.child:
        return child(args.child[0], args.child[1], section)
    config = AnalysisConfig.from_mapping(section)
    shape = (args.n,) * 3
    report = {"n": args.n, "memory": args.memory, "s2_r_max": args.s2_r_max,
              "numba_threads": os.environ.get("NUMBA_NUM_THREADS"),
              "load_before": os.getloadavg(),
              "in_memory_estimate_mib": memory_estimate(shape, config, (True,) * 3)["peak"]
              / 2**20,
              "blockwise_plan": blockwise_estimate(shape, (64,) * 3, config, (True,) * 3, 1.0,
                                                   config.budget_bytes)}
    with tempfile.TemporaryDirectory(dir=args.tmp) as tmp:
        folder = Path(tmp)
        warm = folder / "warm_image.h5"
        voxelize_boolean_image(warm, 40)
        run_analysis(warm, folder, "warm", dict(section, blockwise=True, block=16))
        image = folder / "image.h5"
        start = time.perf_counter()
        report["voxelize"] = voxelize_boolean_image(image, args.n)
        report["write_s"] = time.perf_counter() - start
        report["image_mib_on_disk"] = image.stat().st_size / 2**20
        report["blockwise"] = run_analysis(image, folder, "blockwise", section)
        common = ["--memory", args.memory, "--s2-r-max", args.s2_r_max, "--child", image]
        report["baseline_rss_mib"] = _run_child([__file__, *common, "none"])[1]
        report["per_measure"] = {}
        for measure in () if args.no_alone else config.measures:  # one fresh process each
            wall, peak = _run_child([__file__, *common, measure])
            report["per_measure"][measure] = {
                "peak_rss_mib": peak, "above_baseline_mib": peak - report["baseline_rss_mib"],
                "planned_mib": report["blockwise_plan"][measure]["bytes"] / 2**20,
                "block": report["blockwise_plan"][measure]["block"],
                "seconds": report["blockwise"]["seconds"][measure]}
        if not args.no_compare:
            report["in_memory"] = run_analysis(image, folder, "in_memory",
                                               dict(section, memory=None, blockwise=False))
    if "in_memory" in report:
        ours, ref = report["blockwise"]["scalars"], report["in_memory"]["scalars"]
        report["differences"] = {k: [ours[k], v] for k, v in ref.items() if ours.get(k) != v}
    report["load_after"] = os.getloadavg()
    print(json.dumps(report, indent=1))
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"analysis_out_of_core_{args.n}.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
