"""Densest packing beside RCPGenerator's jammed packing and the Farr–Groot estimate.

For each radius law (``--laws``) the same radii go to three estimates of the densest random
packing:

- ours: ``compaction: {target_solid_fraction: max}`` (periodic box, radius growth from a
  loose start), reported as the nominal solid fraction Σ V_i / V_box, as the union solid
  fraction (overlaps counted once, :func:`voxelize.continuum_solid_fraction`), with the
  paper's convergence criterion checked independently of the packer (scipy's KD-tree, any
  N; the brute force of ``tests/packing/naive.py`` where N is small enough,
  ``--check-max-n``);
- RCPGenerator (K. Desmond; the maintained ``rcpgenerator`` Python package with its C++
  core), jamming the same relative diameters (its ``custom`` distribution) in a periodic
  cube; its hard-sphere solid fraction, its union solid fraction, the largest overlap left
  and whether its box is wide enough for the minimum image (more than the two largest
  diameters' mean twice; where it is not, the overlaps with the further images are counted
  too);
- the Farr–Groot estimate of the same radii (:func:`packing.rcp_estimate.farr_groot_rcp`).

RCPGenerator is built outside the project: ``--peer`` is a git repository (a local path or
a URL) that is cloned sparsely (only the package: ``python_code/python``) into
``--build-dir``, and installed into a virtual environment of its own there (numpy, scipy,
pandas, matplotlib, scikit-build-core, pybind11 from PyPI; cmake, a C++17 compiler and
OpenMP from the system). Each peer run is a subprocess of that environment, reading the
diameters from a text file (one per line) and writing its packing to an ``.npz``.
Usage::

    NUMBA_NUM_THREADS=1 python benchmarks/packing_rcpgenerator.py \\
        --peer https://github.com/KD-physics/RCPGenerator.git [--laws mono uniform] [--n 1000]

The two-decade power law needs a box wider than four times the largest radius at the final
density (minimum image), hence many spheres (``--n 40000``); ``--progress`` then shows how far
our run gets, ``--no-peer`` / ``--no-ours`` run one side (the radii are the same: the packer
draws them first from ``default_rng(seed)``).
"""
import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

import packing
from packing import engine
from packing.distributions import law_from_mapping
from packing.rcp_estimate import farr_groot_rcp
from voxelize import continuum_solid_fraction

PACKAGE = "python_code/python"
SPARSE = [f"/{PACKAGE}/{p}" for p in ("CMakeLists.txt", "pyproject.toml", "README.md",
                                      "LICENSE", "include/", "src/", "python/", "rcptools/")]
BUILD_REQUIREMENTS = ["numpy", "scipy", "pandas", "matplotlib", "scikit-build-core", "pybind11"]

LAWS = {
    "mono": 1.0,
    "uniform": {"law": "uniform", "min": 1.0, "max": 1.4},
    "lognormal": {"law": "lognormal", "median": 1.0, "sigma": 0.3, "min": 0.3, "max": 3.0},
    "power": {"law": "power", "exponent": -3.0, "min": 1.0, "max": 100.0},
}

PEER_DRIVER = """
import sys, time, numpy as np, rcpgenerator
diameters = np.loadtxt(sys.argv[1], ndmin=1)
rcpgenerator.set_num_threads(int(sys.argv[4]))
p = rcpgenerator.Packing(phi=0.05, N=len(diameters), Ndim=3, box=[1.0, 1.0, 1.0],
                         walls=[0, 0, 0], dist={"type": "custom", "custom": list(diameters)},
                         seed=int(sys.argv[3]))
t0 = time.perf_counter()
p.pack()
np.savez(sys.argv[2], positions=np.asarray(p.positions), diameters=np.asarray(p.diameters),
         box=np.asarray(p.box), phi=p.phi_final, steps=p.steps,
         seconds=time.perf_counter() - t0)
"""


def peer_python(build_dir: Path) -> Path:
    return build_dir / "venv" / "bin" / "python"


def build_peer(source: str, build_dir: Path) -> Path:
    """Clone the package part of RCPGenerator and install it into its own venv (once)."""
    python = peer_python(build_dir)
    if python.exists() and subprocess.run([python, "-c", "import rcpgenerator"]).returncode == 0:
        return python
    src = build_dir / "src"
    if not src.exists():
        subprocess.run(["git", "clone", "--quiet", "--no-checkout", source, src], check=True)
        subprocess.run(["git", "-C", src, "sparse-checkout", "set", "--no-cone", *SPARSE],
                       check=True)
        subprocess.run(["git", "-C", src, "checkout", "--quiet"], check=True)
    subprocess.run([sys.executable, "-m", "venv", "--clear", build_dir / "venv"], check=True)
    subprocess.run([python, "-m", "pip", "install", "--quiet", *BUILD_REQUIREMENTS], check=True)
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--no-build-isolation",
                    src / PACKAGE], check=True)
    return python


def run_peer(python: Path, radii, seed: int, threads: int, keep: Path | None = None) -> dict:
    """Jam the relative diameters 2 r with RCPGenerator; its fractions and overlaps."""
    with tempfile.TemporaryDirectory() as tmp:
        d_file, out = Path(tmp) / "diameters.txt", Path(tmp) / "packing.npz"
        np.savetxt(d_file, 2 * np.asarray(radii))
        subprocess.run([python, "-c", PEER_DRIVER, d_file, out, str(seed), str(threads)],
                       check=True, env={**os.environ, "OMP_NUM_THREADS": str(threads)})
        got = dict(np.load(out))
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            np.savez(keep / f"rcpgenerator_n{len(radii)}_seed{seed}.npz", **got)
    x, d, box = got["positions"], got["diameters"], got["box"]
    phi = float(np.pi / 6 * np.sum(d ** 3) / np.prod(box))
    overlap = largest_relative_overlap(x, d / 2, box)
    union = continuum_solid_fraction(np.mod(x, box), d / 2, box, periodic=True)
    two_largest = np.sort(d)[-2:].sum()
    out = {"solid_fraction": phi, "union_solid_fraction": union.value,
           "union_error": union.error, "reported_phi": float(got["phi"]),
           "steps": int(got["steps"]), "seconds": round(float(got["seconds"]), 1),
           "max_overlap": overlap, "size_ratio": float(d.max() / d.min()),
           "box_over_two_largest_diameters": float(np.min(box) / two_largest)}
    if np.min(box) <= two_largest:
        out["max_overlap_all_images"] = largest_overlap_all_images(x, d / 2, box)
    return out


def relative_overlaps(x, r, box):
    """Each sphere's largest (r_i + r_j − d_ij) / (2 min(r_i, r_j)) over every other sphere,
    periodic cube (nearest images, scipy's KD-tree: independent of the packer's neighbour
    lists); −inf where no sphere is within reach.

    The spheres are split into classes of radius (factors of 2); each sphere searches the
    tree of every class of radii up to its own within r_i + that class's largest radius, so
    every touching pair is found from its larger sphere and a grain of a broad law does not
    list the many fines further away than their own size.
    """
    x = np.mod(x, box)
    size_class = np.floor(np.log2(r / r.min())).astype(np.int64)
    members = [np.flatnonzero(size_class == c) for c in range(size_class.max() + 1)]
    trees = [cKDTree(x[m], boxsize=box) if m.size else None for m in members]
    out = np.full(r.size, -np.inf)
    for larger, own in enumerate(members):
        for smaller in range(larger + 1):
            other = members[smaller]
            if own.size == 0 or other.size == 0:
                continue
            found = trees[smaller].query_ball_point(x[own], r[own] + r[other].max(),
                                                    return_sorted=False)
            i = np.repeat(own, [len(f) for f in found])
            j = other[np.concatenate([np.asarray(f, dtype=np.int64) for f in found])]
            i, j = i[i != j], j[i != j]
            dx = x[i] - x[j]
            dx -= box * np.round(dx / box)
            sigma = (r[i] + r[j] - np.linalg.norm(dx, axis=1)) / (2 * np.minimum(r[i], r[j]))
            np.maximum.at(out, i, sigma)
            np.maximum.at(out, j, sigma)
    return out


def criterion_by_kdtree(p):
    """The paper's criterion on a packing (periodic cube) from :func:`relative_overlaps`:
    each sphere's largest relative overlap and whether it is converged
    (0 < σ ≤ its type's σ_max)."""
    sigma = relative_overlaps(p.center, p.radius, p.box)
    return sigma, (sigma > 0) & (sigma <= np.asarray(p.sigma_max)[p.type])


def largest_relative_overlap(x, r, box):
    """max over touching pairs of (r_i + r_j − d_ij) / (2 min(r_i, r_j)), periodic cube
    (nearest images), 0 without overlaps."""
    return float(max(0.0, np.max(relative_overlaps(x, r, box), initial=0.0)))


def largest_overlap_all_images(x, r, box):
    """The largest relative overlap counting every periodic image, not only the nearest:
    pairs whose contact distance r_i + r_j reaches half the box edge, against the 27 shifts
    of the box (a sphere against its own images too)."""
    x = np.mod(x, box)
    big = np.flatnonzero(r + r.max() >= np.min(box) / 2)
    shifts = np.array(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij")).reshape(3, -1).T * box
    worst = 0.0
    for i in big:
        dx = x[i] - x[big][:, None, :] + shifts[None, :, :]
        dist = np.linalg.norm(dx, axis=2)
        dist[big == i, 13] = np.inf                      # the sphere itself, unshifted
        depth = r[i] + r[big][:, None] - dist
        worst = max(worst, float(np.max(depth / (2 * np.minimum(r[i], r[big])[:, None]))))
    return max(0.0, worst)


def our_config(radius, n, seed, sigma_max, max_steps, start_fraction=0.2, increment=0.04,
               rate=1e-3, stagnation_window=1500):
    """n spheres of the law at solid fraction ``start_fraction`` in a periodic cube,
    compacted to the densest converged packing (radius growth at ``rate`` per step by
    ``increment`` between converged states; a relaxation fails once its converged fraction
    has not grown for ``stagnation_window`` steps)."""
    law = law_from_mapping("radius", radius)
    side = float((n * law.mean_volume() / start_fraction) ** (1 / 3))
    return {"box": [side] * 3, "seed": seed,
            "types": {"s": {"count": n, "radius": radius, "sigma_max": sigma_max}},
            "engine": {"max_steps": max_steps, "stagnation_window": stagnation_window},
            "protocol": [{"name": "densest", "compaction": {
                "target_solid_fraction": "max", "rate": rate, "increment": increment,
                "refinements": 3}}]}


def run_ours(radius, n, seed, sigma_max, max_steps, check_max_n, schedule, progress=False,
             keep=None):
    """Our densest packing of ``n`` radii of the law (``schedule``: the keyword arguments
    of :func:`our_config` after ``max_steps``), checked by the paper's criterion from
    scipy's KD-tree (any N) and by ``tests/packing/naive.py`` (N ≤ ``check_max_n``); kept
    as ``ours_n{N}_seed{seed}.npz`` in ``keep`` if given."""
    t0 = time.perf_counter()
    p = packing.run(our_config(radius, n, seed, sigma_max, max_steps, **schedule),
                    progress_stream=sys.stderr if progress else None, log_interval=60.0)
    seconds = time.perf_counter() - t0
    stage = p.config["run"]["stages"][-1]
    union = continuum_solid_fraction(p.center, p.radius, p.box, periodic=True)
    densest = stage.get("densest") or {}
    out = {"n": p.n, "steps": p.steps, "termination": stage["termination"],
           "converged": bool(p.converged), "densest_step": densest.get("step"),
           "densest_failed": densest.get("failed"), "diagnosis": stage.get("diagnosis"),
           "solid_fraction": float(engine.solid_fraction(p.radius, p.box)),
           "union_solid_fraction": union.value, "union_error": union.error,
           "seconds": round(seconds, 1), "size_ratio": float(p.radius.max() / p.radius.min())}
    sigma, ok = criterion_by_kdtree(p)
    out["kdtree_converged_fraction"] = float(ok.mean())
    out["kdtree_max_overlap"] = float(sigma.max())
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
        np.savez(keep / f"ours_n{p.n}_seed{seed}.npz", center=p.center, radius=p.radius,
                 box=p.box, steps=p.steps)
    if p.n <= check_max_n:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from tests.packing import naive
        ok = naive.converged(p.center, p.radius, p.type, p.sigma_max, np.array([True]),
                             p.box, p.periodic)
        out["brute_force_converged_fraction"] = float(ok.mean())
    return out, p.radius


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer", default="https://github.com/KD-physics/RCPGenerator.git",
                    help="RCPGenerator git repository: a local path or a URL")
    ap.add_argument("--build-dir", type=Path, default=Path("/tmp/rcpgenerator"),
                    help="where the peer is cloned and built (outside the project)")
    ap.add_argument("--laws", nargs="+", default=list(LAWS), choices=list(LAWS))
    ap.add_argument("--n", type=int, nargs="+", default=[1000],
                    help="spheres per law (one value, or one per law)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sigma-max", type=float, default=0.02)
    ap.add_argument("--max-steps", type=int, default=40000)
    ap.add_argument("--start-solid-fraction", type=float, default=0.2,
                    help="our random start's nominal solid fraction")
    ap.add_argument("--increment", type=float, default=0.04,
                    help="our compaction step between converged states (relative)")
    ap.add_argument("--rate", type=float, default=1e-3,
                    help="our radius growth per step while compacting")
    ap.add_argument("--stagnation-window", type=int, default=1500,
                    help="steps without a gain of our converged fraction before a "
                         "relaxation counts as failed")
    ap.add_argument("--progress", action="store_true",
                    help="our progress lines and converged states on stderr")
    ap.add_argument("--no-ours", action="store_true",
                    help="only the peer and Farr–Groot, on radii sampled from the law")
    ap.add_argument("--no-peer", action="store_true", help="only ours and Farr–Groot")
    ap.add_argument("--check-max-n", type=int, default=1000,
                    help="brute-force convergence check up to this many spheres")
    ap.add_argument("--threads", type=int, default=1, help="RCPGenerator's OpenMP threads")
    ap.add_argument("--keep", type=Path, help="folder to keep both packings in (.npz)")
    args = ap.parse_args()
    counts = args.n * len(args.laws) if len(args.n) == 1 else args.n
    if len(counts) != len(args.laws):
        raise SystemExit(f"--n: give one value or one per law ({len(args.laws)})")
    if args.progress:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    python = None if args.no_peer else build_peer(args.peer, args.build_dir.resolve())
    rows = []
    for name, n in zip(args.laws, counts):
        radius = LAWS[name]
        row = {"law": name, "radius": radius}
        if args.no_ours:
            radii = law_from_mapping("radius", radius).sample(np.random.default_rng(args.seed), n)
        else:
            schedule = {"start_fraction": args.start_solid_fraction,
                        "increment": args.increment, "rate": args.rate,
                        "stagnation_window": args.stagnation_window}
            row["ours"], radii = run_ours(radius, n, args.seed, args.sigma_max, args.max_steps,
                                          args.check_max_n, schedule, args.progress,
                                          args.keep)
        row["n"] = len(radii)
        row["farr_groot"] = farr_groot_rcp(radii)
        row["farr_groot_law"] = farr_groot_rcp(law_from_mapping("radius", radius))
        if python is not None:
            row["rcpgenerator"] = run_peer(python, radii, args.seed, args.threads, args.keep)
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(json.dumps({"benchmark": "packing_rcpgenerator", "peer": args.peer,
                      "sigma_max": args.sigma_max, "rate": args.rate,
                      "stagnation_window": args.stagnation_window, "uptime": os.getloadavg(), "rows": rows},
                     indent=1))


if __name__ == "__main__":
    main()
