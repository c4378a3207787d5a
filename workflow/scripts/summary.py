"""The study's summary table: one row per variant and resolution, every scalar of every stage.

Inputs are ``kind:variant[:h[:axis]]=path`` pairs, kind ``packing`` (packing.h5 of the variant:
its convergence state, ``packing_*`` columns), ``surface`` (continuum_surface.json of the
variant: the exact surface of its spheres, ``specific_surface_continuum``), ``analysis`` (analysis.json: every key,
including the image's voxel and continuum solid fractions) or ``permeability``
(permeability_<axis>.json: every key suffixed with ``_<axis>``; with a fourth name part, the
bounce-back scheme of a run beside the study's, ``_<axis>_<scheme>``). The analysis rows come from
``analysis.summarize``; this script adds the variant, its packing's convergence and the
permeability columns. Writes a TSV (for tools) and an HTML table (for the report); both put
the columns a reader looks for first (KEY_COLUMNS), every other after.
"""
import argparse
import csv
import html
import json
import math
from collections import defaultdict

from analysis import summarize
from packing.acceptance import convergence_state

PERMEABILITY_SHARED = ("axis", "voxel_size")
#: JSON blobs and paths: on the provenance page, not in the table
NOT_TABULATED = ("config", "versions", "image", "source")
AXES = "xyz"
#: The columns a reader looks for, in this order; every other column follows.
KEY_COLUMNS = ("variant", "voxel_size", "porosity", "solid_fraction_continuum", "mf_specific_surface",
               "specific_surface_continuum", "mf_euler_density",
               *(f"k_darcy_{a}" for a in AXES), *(f"converged_{a}" for a in AXES),
               *(f"percolating_{a}" for a in AXES), *(f"tortuosity_{a}" for a in AXES),
               "packing_converged", "packing_accepted_unconverged", "nx", "ny", "nz",
               "solid_fraction_voxels")


def collect(pairs):
    """Return the rows, sorted by variant then decreasing voxel size."""
    analysis_paths = defaultdict(dict)
    permeability_paths = defaultdict(dict)
    per_variant = defaultdict(dict)
    for pair in pairs:
        name, path = pair.split("=", 1)
        kind, variant, *resolution_axis = name.split(":")
        if kind == "packing":
            per_variant[variant].update(convergence_state(path))
            continue
        if kind == "surface":
            surface = json.loads(open(path).read())
            per_variant[variant]["specific_surface_continuum"] = surface["specific_surface"]
            continue
        resolution, *axis_scheme = resolution_axis
        if kind == "analysis":
            analysis_paths[variant][float(resolution)] = path
        elif kind == "permeability":
            permeability_paths[(variant, float(resolution))]["_".join(axis_scheme)] = path
        else:
            raise SystemExit(f"unknown input kind {kind!r} in {pair!r}")
    rows = []
    for variant, by_h in analysis_paths.items():
        for row in summarize([by_h[h] for h in sorted(by_h)]):
            h = float(row["voxel_size"])
            row = {"variant": variant, **per_variant.get(variant, {}), **row}
            for suffix, path in sorted(permeability_paths[(variant, h)].items()):
                result = json.loads(open(path).read())
                if not math.isclose(result["voxel_size"], h, rel_tol=1e-9):
                    raise SystemExit(f"{path}: voxel_size {result['voxel_size']} but the "
                                     f"analysis of the same resolution says {h}")
                row.update({f"{key}_{suffix}": value for key, value in result.items()
                            if key not in PERMEABILITY_SHARED + NOT_TABULATED})
            rows.append(row)
    return sorted(rows, key=lambda r: (r["variant"], -float(r["voxel_size"])))


def columns(rows):
    """KEY_COLUMNS first (those present; k of the further bounce-back schemes right after the
    study's), then every other key in first-seen order."""
    key = [c for c in KEY_COLUMNS if any(c in r for r in rows)]
    further_k = [c for c in dict.fromkeys(c for r in rows for c in r)
                 if c.startswith("k_darcy_") and c not in key]
    after_k = max((i + 1 for i, c in enumerate(key) if c.startswith("k_darcy_")), default=len(key))
    seen = dict.fromkeys(key[:after_k] + further_k + key[after_k:])
    for row in rows:
        seen.update(dict.fromkeys(row))
    return list(seen)


def _cell(value):
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def write_html(rows, names, path):
    header = "".join(f"<th>{html.escape(n)}</th>" for n in names)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(r.get(n, '')))}</td>" for n in names)
                   + "</tr>" for r in rows)
    with open(path, "w") as fh:
        fh.write("<!DOCTYPE html><html><head><meta charset='utf-8'><style>"
                 "table{border-collapse:collapse;font:12px sans-serif}"
                 "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
                 "th{background:#eee;position:sticky;top:0}</style></head><body>"
                 f"<table><thead><tr>{header}</tr></thead><tbody>{body}</tbody></table>"
                 "</body></html>\n")


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("inputs", nargs="+", help="kind:variant:h[:axis[:scheme]]=path")
    parser.add_argument("--tsv", required=True)
    parser.add_argument("--html", required=True)
    args = parser.parse_args()
    rows = collect(args.inputs)
    names = columns(rows)
    with open(args.tsv, "w", newline="") as fh:
        writer = csv.DictWriter(fh, names, delimiter="\t", restval="")
        writer.writeheader()
        writer.writerows(rows)
    write_html(rows, names, args.html)


if __name__ == "__main__":
    main()
