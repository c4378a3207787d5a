"""The paper's convergence criterion checked on a saved packing, independently of the packer.

    python benchmarks/packing_check.py PACKING.h5 [PACKING.h5 ...] [--no-union]

For each ``packing.h5`` (a finished run or a checkpoint, which has the same layout): per
sphere type the spheres over their window (largest relative overlap above σ_max) and the
isolated ones (touching nobody), from scipy's KD-tree
(:func:`packing_rcpgenerator.criterion_by_kdtree`), not from the packer's neighbour lists;
the nominal solid fraction and, unless ``--no-union``, the union solid fraction (overlaps
counted once, :func:`voxelize.continuum_solid_fraction`). Periodic boxes only. One JSON
line per file.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

import packing
from packing import engine
from packing_rcpgenerator import criterion_by_kdtree
from pipeline_common import InputFileError
from voxelize import continuum_solid_fraction


def check(path: Path, union: bool) -> dict:
    """The criterion's failures by type, and the solid fractions, of one saved packing."""
    p = packing.read(path)
    if not np.all(p.periodic):
        raise SystemExit(f"{path}: only periodic boxes are checked (periodic = {p.periodic})")
    t0 = time.perf_counter()
    sigma, ok = criterion_by_kdtree(p)
    types = {}
    for t, name in enumerate(p.config["types"]):
        own = p.type == t
        types[name] = {"count": int(own.sum()),
                       "over_window": int((~ok[own] & (sigma[own] > 0)).sum()),
                       "isolated": int((sigma[own] <= 0).sum())}
    out = {"file": str(path), "steps": int(p.steps), "n": int(p.n),
           "converged_fraction": float(ok.mean()),
           "max_overlap": float(sigma.max()), "types": types,
           "solid_fraction": float(engine.solid_fraction(p.radius, p.box)),
           "check_s": round(time.perf_counter() - t0, 1)}
    if union:
        u = continuum_solid_fraction(p.center, p.radius, p.box, periodic=True)
        out["union_solid_fraction"], out["union_error"] = u.value, u.error
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("packings", nargs="+", type=Path, help="packing.h5 or checkpoint files")
    ap.add_argument("--no-union", action="store_true", help="skip the union solid fraction")
    args = ap.parse_args()
    for path in args.packings:
        try:
            print(json.dumps(check(path, not args.no_union)), flush=True)
        except InputFileError as error:
            raise SystemExit(f"packing_check: {error}") from None


if __name__ == "__main__":
    main()
