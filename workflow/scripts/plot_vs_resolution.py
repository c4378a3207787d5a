"""Every quantity of the summary against the voxel size h, one colour per variant: porosity,
specific surface, integral of mean curvature and Euler density (per volume) of the image,
and k and tortuosity per flow axis. Beside them the continuum values of the packing (the
exact solid fraction and surface of the union of the spheres) as horizontal lines, the
extrapolation to h → 0 (analysis.resolution) as a dashed line, its uncertainty shaded
between h = 0 and the finest h and as a bar at h = 0, and the published values of the sample
when the study gives report.reference.
"""
import argparse
import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from report_tables import AXES, by_resolution, k_runs, number, read_rows, variants

from analysis.resolution import FINEST, extrapolate_to_zero

#: (panel title, summary columns with their legend names, continuum column, 1 − it?)
PANELS = (
    ("porosity φ", {"porosity": ""}, "solid_fraction_continuum", True),
    ("specific surface S_V (1/µm)", {"mf_specific_surface": ""}, "specific_surface_continuum", False),
    ("integral of mean curvature per volume M_V (1/µm²)", {"mf_mean_curvature_density": ""}, None, False),
    ("Euler density χ_V (1/µm³)", {"mf_euler_density": ""}, None, False),
    ("permeability k (D)", None, None, False),  # one line per flow axis and bounce-back scheme
    ("tortuosity τ", {f"tortuosity_{a}": a for a in AXES}, None, False),
)
MARKERS = {"": "o", "x": "o", "y": "s", "z": "^"}


def _region_text(flow_region):
    if not flow_region:
        return "the whole image"
    return ("sub-volume [" + ", ".join(f"{v:g}" for v in flow_region[:3]) + "]–["
            + ", ".join(f"{v:g}" for v in flow_region[3:]) + "] µm")


def draw_panel(ax, rows, title, columns, continuum, one_minus, reference):
    """One quantity against h for every variant (and axis); returns whether it had data."""
    drawn = False
    notes = set()
    for vi, variant in enumerate(variants(rows)):
        mine = by_resolution(rows, variant)
        h = np.array([number(r["voxel_size"]) for r in mine])
        colour = f"C{vi}"
        for column, axis in columns.items():
            values = np.array([number(r.get(column)) for r in mine])
            if not np.isfinite(values).any():
                continue
            drawn = True
            axis, _, scheme = axis.partition("_")  # "x_halfway": a further bounce-back scheme
            name = variant + (f", {axis}" if axis else "") + (f" {scheme}" if scheme else "")
            ax.plot(h, values, marker=MARKERS[axis], color=colour, linestyle=":" if scheme else "-",
                    label=name)
            fit = extrapolate_to_zero(h, values)
            if fit.available:
                grid = np.array([0.0, max(fit.h)])
                ax.plot(grid, fit.line(grid), color=colour, linestyle="--", linewidth=1)
                reach = np.array([0.0, min(fit.h)])  # the band where it extrapolates
                ax.fill_between(reach, fit.line(reach) - fit.error, fit.line(reach) + fit.error,
                                color=colour, alpha=0.15, linewidth=0)
                ax.errorbar([0.0], [fit.value], yerr=[fit.error], color=colour,
                            marker=MARKERS[axis], markerfacecolor="white", capsize=4)
            else:
                notes.add(fit.note)
        if continuum and continuum in mine[-1] and math.isfinite(number(mine[-1][continuum])):
            value = number(mine[-1][continuum])
            ax.axhline(1 - value if one_minus else value, color=colour, linestyle=":",
                       linewidth=1.5, label=f"{variant}, continuum (exact)")
    if reference and drawn:
        if title.startswith("porosity") and reference.get("porosity") is not None:
            ax.axhline(reference["porosity"], color="k", linestyle="-.", label="published")
        if title.startswith("permeability") and reference.get("k_darcy"):
            lo, hi = reference["k_darcy"]
            ax.axhspan(lo, hi, color="0.8", alpha=0.6, label="published range")
    if not drawn:
        ax.text(0.5, 0.5, "not in the summary", transform=ax.transAxes, ha="center")
    elif notes:
        ax.text(0.02, 0.02, "\n".join(sorted(notes)), transform=ax.transAxes, fontsize=7,
                va="bottom")
    return drawn


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("summary", help="summary.tsv")
    parser.add_argument("--reference", default="null", help="report.reference as JSON")
    parser.add_argument("--flow-region", type=float, nargs=6)
    parser.add_argument("-o", "--output", required=True, help="PNG")
    args = parser.parse_args()
    rows = read_rows(args.summary)
    reference = json.loads(args.reference)
    fig, axes = plt.subplots(2, 3, figsize=(14, 8.2), constrained_layout=True)
    for ax, (title, columns, continuum, one_minus) in zip(axes.flat, PANELS):
        columns = columns or {f"k_darcy_{s}": s for s in k_runs(rows)}
        draw_panel(ax, rows, title, columns, continuum, one_minus, reference)
        if title.startswith(("permeability", "tortuosity")):
            title = f"{title}\nin {_region_text(args.flow_region)}"
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("voxel size h (µm)")
        ax.set_ylabel(title.split(" (")[0].split("\n")[0])
        ax.set_xlim(left=-0.05 * max(number(r["voxel_size"]) for r in rows))
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("Against resolution: measured (solid), extrapolated to h → 0 (dashed; shaded "
                 "band and bar at h = 0: its uncertainty), continuum (dotted)\nh → 0: "
                 f"least-squares line over the finest ≤ {FINEST} resolutions (two: the line through "
                 "them); uncertainty: fit error and distance to other extrapolations "
                 "(analysis.resolution)", fontsize=9)
    fig.savefig(args.output, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main()
