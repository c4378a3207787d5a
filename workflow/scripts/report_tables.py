"""What the report's first page and its figures read from the study's tables: the summary
rows, the state of every LBM run and the representative-volume runs. Imported by headline.py, plot_vs_resolution.py and
plot_representative_volume.py (the scripts' folder is on their path)."""
import csv
import json
import math

AXES = "xyz"

#: Relative change between the two finest resolutions (or the two largest cubes) below which
#: the first page calls a quantity converged.
CONVERGED_WITHIN = 0.05


def read_rows(path):
    """The rows of a summary.tsv (strings)."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def number(text):
    """A cell as a float; NaN when empty or not a number."""
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def flag(text):
    """A True/False (or 1/0) cell as a bool; None when empty."""
    if text in (None, ""):
        return None
    return str(text).strip().lower() in ("true", "1", "1.0", "yes")


def lbm_state(row, axis):
    """The state of the LBM run of a summary row along ``axis``: ``converged``, ``step cap``
    (stopped at lbm.max_steps before its tolerance was met), ``not percolating`` (no pore
    path: k = 0 exactly, no time steps), ``diverged`` (a non-finite k) or ``not run``."""
    if row.get(f"k_darcy_{axis}", "") == "":
        return "not run"
    if not math.isfinite(number(row[f"k_darcy_{axis}"])):
        return "diverged"
    if flag(row.get(f"percolating_{axis}")) is False:
        return "not percolating"
    return "converged" if flag(row.get(f"converged_{axis}")) else "step cap"


def k_runs(rows):
    """The suffixes of the k columns of the rows: each flow axis with the study's bounce-back
    scheme (``x``), then each axis with every scheme run beside it (``x_halfway``)."""
    present = {c.removeprefix("k_darcy_") for r in rows for c, v in r.items()
               if c.startswith("k_darcy_") and v != ""}
    primary = [a for a in AXES if a in present]
    return primary + sorted(present - set(primary), key=lambda s: (s.partition("_")[2], s))


def scheme_of(rows, suffix):
    """The bounce-back scheme of the k column ``k_darcy_<suffix>``: the one the suffix names
    (``x_halfway``), else the study's as its runs recorded it (``lbm_bounce_back_x``)."""
    axis, _, scheme = suffix.partition("_")
    return scheme or next((r[f"lbm_bounce_back_{axis}"] for r in rows
                           if r.get(f"lbm_bounce_back_{axis}")), "")


def k_label(rows, suffix):
    """``k<sub>x</sub>``, with the bounce-back scheme when the rows hold more than one."""
    label = f"k<sub>{suffix.partition('_')[0]}</sub>"
    if any("_" in s for s in k_runs(rows)):
        label += f" {scheme_of(rows, suffix)}"
    return label


def variants(rows):
    """The variants of the rows, in order of first appearance."""
    return list(dict.fromkeys(r["variant"] for r in rows))


def by_resolution(rows, variant):
    """The rows of one variant, coarsest first."""
    return sorted((r for r in rows if r["variant"] == variant),
                  key=lambda r: -number(r["voxel_size"]))


def relative_change(old, new):
    """|new − old| / |new|; NaN where undefined."""
    if not (math.isfinite(old) and math.isfinite(new)) or new == 0:
        return math.nan
    return abs(new - old) / abs(new)


def read_rev(pairs):
    """``variant:edge:axis=permeability.json`` pairs -> {variant: {axis: [(edge, k_darcy,
    porosity, state)]}}, edges increasing; the state as in :func:`lbm_state`."""
    out = {}
    for pair in pairs:
        name, path = pair.split("=", 1)
        variant, edge, axis = name.split(":")
        result = json.loads(open(path).read())
        row = {f"{key}_{axis}": str(value) for key, value in result.items()}
        out.setdefault(variant, {}).setdefault(axis, []).append(
            (float(edge), float(result["k_darcy"]), float(result["porosity"]),
             lbm_state(row, axis)))
    for axes in out.values():
        for runs in axes.values():
            runs.sort()
    return out

