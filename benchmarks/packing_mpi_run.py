"""Strong scaling of whole packer runs (``packing.run``) over MPI ranks and numba threads.

    python benchmarks/packing_mpi_run.py [--n 100000] [--steps 200] [--repeats 3]

For each N it runs, interleaved ``--repeats`` times on the same config: 2 ranks × 1 thread
(``mpiexec -n 2 python -m mpi4py ... --worker``, NUMBA_NUM_THREADS=1), 1 rank × 2 threads
and 1 rank × 1 thread (the baseline); each worker times ``packing.run`` alone (not the
start-up). The config: the paper's size laws (0.2 % grains, lognormal median 40 µm in
10–100 µm; fines, power law −3 in 1–10 µm; the same as benchmarks/packing_mpi.py) in the
paper's box scaled to N (1150 µm at 10⁶), all periodic, ``--steps`` steps from the random
start (``until: max_steps``), where the overlaps and the list rebuilds are heaviest.
Prints JSON with the medians and ratios; writes ``benchmarks/out/packing_mpi_run.json``.

``--baseline DIR`` adds, interleaved, 1 rank × 1 thread with the ``packing`` package of
another source tree (e.g. ``git archive 7744d89 packing pipeline_common | tar -x -C DIR``,
the engine before it ran through the MPI layer): the one-rank cost of the layer.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

GRAINS = {"law": "lognormal", "median": 40.0, "sigma": 0.35, "min": 10.0, "max": 100.0}
FINES = {"law": "power", "exponent": -3.0, "min": 1.0, "max": 10.0}
GRAIN_FRACTION = 0.002
BOX_AT_A_MILLION = 1150.0  # µm


def config(n: int, steps: int) -> dict:
    grains = max(1, round(GRAIN_FRACTION * n))
    edge = BOX_AT_A_MILLION * (n / 1e6) ** (1 / 3)
    return {"box": [edge] * 3, "seed": 1,
            "types": {"grains": {"count": grains, "radius": GRAINS, "sigma_max": 0.05},
                      "fines": {"count": n - grains, "radius": FINES, "sigma_max": 0.02}},
            "engine": {"max_steps": steps, "until": "max_steps"}}


def worker(path: str, tree: str | None) -> None:
    if tree:
        sys.path.insert(0, tree)
    from mpi4py import MPI

    import packing
    comm = MPI.COMM_WORLD
    cfg = json.loads(Path(path).read_text())
    comm.Barrier()
    t0 = time.perf_counter()
    result = packing.run(cfg, comm)
    seconds = time.perf_counter() - t0
    if comm.Get_rank() == 0:
        print(json.dumps({"seconds": seconds, "n": result.n, "steps": result.steps,
                          "rebuilds": result.config["run"]["stages"][0]["rebuilds"]}))


def launch(path: Path, ranks: int, threads: int, tree: str | None = None) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
    command = [sys.executable, "-m", "mpi4py", __file__, "--worker", str(path)] + \
        (["--tree", tree] if tree else [])
    if ranks > 1:
        command = [str(Path(sys.executable).with_name("mpiexec")), "-n", str(ranks)] + command
    out = subprocess.run(command, env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=float, nargs="+", default=[1e5])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", help="source tree of a baseline packing package")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--tree", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.tree)
        return
    out_dir = REPO / "benchmarks" / "out"
    out_dir.mkdir(parents=True, exist_ok=True)
    setups = {"2x1": (2, 1, None), "1x2": (1, 2, None), "1x1": (1, 1, None)}
    if args.baseline:
        setups["1x1_baseline"] = (1, 1, args.baseline)
    report = {"machine": "shared 2-core machine (other jobs running); medians of repeats",
              "load_average_start": os.getloadavg()[0], "results": []}
    for n in map(int, args.n):
        path = out_dir / f"packing_mpi_run_{n}.json.cfg"
        path.write_text(json.dumps(config(n, args.steps)))
        for ranks, threads, tree in setups.values():  # warm numba's caches serially
            if ranks == 1 and threads == 1:
                launch(path, 1, 1, tree)
        times = {name: [] for name in setups}
        for _ in range(args.repeats):
            for name, (ranks, threads, tree) in setups.items():
                record = launch(path, ranks, threads, tree)
                times[name].append(record["seconds"])
        median = {name: statistics.median(values) for name, values in times.items()}
        report["results"].append({
            "n": n, "steps": args.steps, "seconds": times, "median_seconds": median,
            "speedup_2x1_over_1x1": median["1x1"] / median["2x1"],
            "speedup_1x2_over_1x1": median["1x1"] / median["1x2"],
            "ratio_2x1_over_1x2": median["1x2"] / median["2x1"],
            "ratio_1x1_over_baseline": median["1x1"] / median["1x1_baseline"]
            if args.baseline else None})
    report["load_average_end"] = os.getloadavg()[0]
    (out_dir / "packing_mpi_run.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
