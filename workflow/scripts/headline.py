"""The report's first page: the headline numbers of the study in one short table per variant.

``python headline.py SUMMARY.tsv [--rev VARIANT:EDGE:AXIS=PERMEABILITY.json ...]
[--flow-region X0 Y0 Z0 X1 Y1 Z1] [--reference JSON] -o HEADLINE.html`` writes an HTML
fragment (no page around it): per variant and voxel size h the porosity, specific surface,
Euler density and k per flow axis with the state of its LBM run (converged / step cap /
diverged / not percolating), then the extrapolation to h → 0 and the continuum values;
the packing's convergence; whether each quantity is converged in h (and k in the size of
the sub-volume, from the representative-volume runs); the published values when the study
gives ``report.reference``. Every number cell carries its unrounded value in ``data-value``.
"""
import argparse
import html
import json
import math

from report_tables import (
    CONVERGED_WITHIN,
    by_resolution,
    flag,
    k_label,
    k_runs,
    lbm_state,
    number,
    read_rev,
    read_rows,
    relative_change,
    scheme_of,
    variants,
)

from analysis.resolution import METHOD, extrapolate_to_zero

#: (column, header) of the numbers of the headline table, k columns after them.
COLUMNS = (("porosity", "porosity φ"), ("mf_specific_surface", "specific surface S<sub>V</sub> (1/µm)"),
           ("mf_euler_density", "Euler density χ<sub>V</sub> (1/µm³)"))
STATE_COLOURS = {"converged": "#e6f4e6", "step cap": "#fde2c8", "not percolating": "#e8e8e8",
                 "diverged": "#f8c8c8", "not run": "#ffffff"}


def _format(value, error=None):
    if not math.isfinite(value):
        return "–"
    text = f"{value:.4g}"
    return f"{text} ± {error:.2g}" if error is not None and math.isfinite(error) else text


def _cell(value, error=None, extra="", **attrs):
    """A number cell: the rounded text (± error), its exact value in data-value, and
    further attributes (``data_state="..."`` becomes ``data-state='...'``)."""
    if math.isfinite(value):
        attrs = {"data_value": repr(value), **attrs}
    text = "".join(f" {key.replace('_', '-')}='{html.escape(str(v))}'" for key, v in attrs.items())
    return f"<td{text}>{html.escape(_format(value, error))}{extra}</td>"


def _beside(value, scheme, state=None, error=None):
    """A line below a k: the value of a further bounce-back scheme (its exact value in
    data-value, the scheme in data-scheme, the state of its run in data-state)."""
    attrs = f" data-scheme='{html.escape(scheme)}'" + (f" data-value='{value!r}'" if math.isfinite(value) else "")
    attrs += f" data-state='{html.escape(state)}'" if state else ""
    return (f"<br><small{attrs}>{html.escape(scheme)}: {html.escape(_format(value, error))}"
            + (f" ({html.escape(state)})" if state else "") + "</small>")


def _k_cell(row, axis, beside=()):
    """k along ``axis`` with the state of its LBM run, coloured by the state; below it, k of
    each further bounce-back scheme of ``beside`` with the state of its run."""
    state = lbm_state(row, axis)
    others = "".join(_beside(number(row.get(f"k_darcy_{axis}_{s}")), s, lbm_state(row, f"{axis}_{s}"))
                     for s in beside)
    return _cell(number(row.get(f"k_darcy_{axis}")), extra=f" <small>({html.escape(state)})</small>" + others,
                 data_state=state, style=f"background:{STATE_COLOURS[state]}")


def _packing_state(row):
    converged = flag(row.get("packing_converged"))
    if converged is None:
        return None
    if converged:
        return "converged"
    accepted = " (accepted unconverged)" if flag(row.get("packing_accepted_unconverged")) else ""
    ended = row.get("packing_termination") or "?"
    return f"NOT converged, ended by {ended}{accepted}"


def _convergence_in_h(rows, column, label):
    """A sentence: the relative change of ``column`` between the two finest resolutions."""
    finest = [r for r in rows if math.isfinite(number(r.get(column)))][-2:]
    if len(finest) < 2:
        return f"{label}: one resolution only, convergence in h unknown"
    old, new = (number(r[column]) for r in finest)
    h_old, h_new = (number(r["voxel_size"]) for r in finest)
    return f"{label}: " + _verdict(old, new, "h", f"h = {h_old:g} to {h_new:g} µm")


def _convergence_in_size(runs, axis, h):
    """A sentence: k along ``axis`` against the cube edge, and its change between the two
    largest cubes."""
    listing = ", ".join(f"{edge:g} µm: {_format(k)} D ({state})" for edge, k, _, state in runs)
    if len(runs) < 2:
        return f"k<sub>{axis}</sub> at h = {h} µm, cube edge {listing}: one size only, convergence in size unknown"
    return (f"k<sub>{axis}</sub> at h = {h} µm against the cube edge ({listing}): "
            + _verdict(runs[-2][1], runs[-1][1], "size", f"{runs[-2][0]:g} to {runs[-1][0]:g} µm"))


def _verdict(old, new, kind, span):
    """"converged in KIND" or not, by the relative change from ``old`` to ``new`` over
    ``span``, with the change and the threshold."""
    change = relative_change(old, new)
    verdict = f"converged in {kind}" if change <= CONVERGED_WITHIN else f"NOT converged in {kind}"
    return (f"{verdict} (changes by {100 * change:.3g} % from {span}; threshold "
            f"{100 * CONVERGED_WITHIN:g} %)")


def _against_reference(row, axes, reference):
    """A sentence: the finest resolution's porosity and k per axis beside the published
    values, and where those come from."""
    h = number(row["voxel_size"])
    parts = []
    if reference.get("porosity") is not None:
        parts.append(f"porosity {number(row.get('porosity')):.4g} (published {reference['porosity']:g})")
    if reference.get("k_darcy"):
        lo, hi = reference["k_darcy"]
        for axis in axes:
            k = number(row.get(f"k_darcy_{axis}"))
            where = "within" if lo <= k <= hi else ("below" if k < lo else "above")
            parts.append(f"k<sub>{axis}</sub> = {k:.4g} D, {where} the published {lo:g}–{hi:g} D")
    return (f"Against the published values at h = {h:g} µm: " + "; ".join(parts)
            + ". Published values: " + html.escape(reference.get("sample", "the sample")) + " ("
            + html.escape(reference["source"]) + ").")


def variant_section(variant, rows, rev, flow_region, rev_resolution, reference):
    """The HTML of one variant: its table and the sentences on convergence."""
    runs = k_runs(rows)  # flow axes; with further bounce-back schemes also "x_halfway" etc.
    axes = [a for a in runs if "_" not in a]
    beside = list(dict.fromkeys(r.partition("_")[2] for r in runs if "_" in r))
    schemes = (f"<br><small>{html.escape(scheme_of(rows, axes[0]))}; below: "
               + html.escape(", ".join(beside)) + "</small>") if beside and axes else ""
    header = ("<tr><th>h (µm)</th>" + "".join(f"<th>{title}</th>" for _, title in COLUMNS)
              + "".join(f"<th>k<sub>{a}</sub> (D){schemes}</th>" for a in axes) + "</tr>")
    body = []
    for row in rows:
        body.append(f"<tr><td data-value='{number(row['voxel_size'])!r}'>{number(row['voxel_size']):g}</td>"
                    + "".join(_cell(number(row.get(c))) for c, _ in COLUMNS)
                    + "".join(_k_cell(row, a, beside) for a in axes) + "</tr>")
    h = [number(r["voxel_size"]) for r in rows]
    fits = {c: extrapolate_to_zero(h, [number(r.get(c)) for r in rows])
            for c in [c for c, _ in COLUMNS] + [f"k_darcy_{a}" for a in runs]}
    body.append("<tr class='extrapolated'><td>h → 0</td>"
                + "".join(_cell(fits[c].value, fits[c].error) for c, _ in COLUMNS)
                + "".join(_cell(fits[f"k_darcy_{a}"].value, fits[f"k_darcy_{a}"].error, extra="".join(
                    _beside(fits[f"k_darcy_{a}_{s}"].value, s, error=fits[f"k_darcy_{a}_{s}"].error)
                    for s in beside)) for a in axes)
                + "</tr>")
    last = rows[-1]
    continuum = [1 - number(last.get("solid_fraction_continuum")),
                 number(last.get("specific_surface_continuum")), math.nan]
    if any(math.isfinite(v) for v in continuum):
        body.append("<tr class='continuum'><td>continuum</td>" + "".join(_cell(v) for v in continuum)
                    + "".join("<td>–</td>" for _ in axes) + "</tr>")
    if reference:
        k_range = reference.get("k_darcy")
        k_text = f"{k_range[0]:g}–{k_range[1]:g}" if k_range else "–"
        phi = reference.get("porosity")
        body.append("<tr class='reference'><td>published</td>"
                    + (_cell(phi) if phi is not None else "<td>–</td>") + "<td>–</td><td>–</td>"
                    + "".join(f"<td>{html.escape(k_text)}</td>" for _ in axes) + "</tr>")
    sentences = []
    state = _packing_state(last)
    if state:
        sentences.append(f"Packing: {html.escape(state)}.")
    states = {(number(r["voxel_size"]), a): lbm_state(r, a) for r in rows for a in runs}
    bad = {key: s for key, s in states.items() if s != "converged"}
    sentences.append(f"LBM: all {len(states)} runs converged." if not bad else
                     "LBM: " + "; ".join(f"h = {hh:g} µm along {a.replace('_', ' (', 1)}"
                                         + (")" if "_" in a else "") + f": {s}"
                                         for (hh, a), s in bad.items())
                     + f" (of {len(states)} runs).")
    region = ("the flow sub-volume [" + ", ".join(f"{v:g}" for v in flow_region[:3]) + "]–["
              + ", ".join(f"{v:g}" for v in flow_region[3:]) + "] µm") if flow_region else "the whole image"
    flow_porosity = number(last.get(f"porosity_{axes[0]}")) if axes else math.nan
    flow_porosity = (f" (porosity {flow_porosity:.4g} at h = {number(last['voxel_size']):g} µm)"
                     if math.isfinite(flow_porosity) else "")
    sentences.append(f"k is computed in {region}{flow_porosity}; porosity, S<sub>V</sub> and "
                     "χ<sub>V</sub> of the whole image.")
    labels = [(c, t.split(" (")[0]) for c, t in COLUMNS]
    for column, label in labels + [(f"k_darcy_{a}", k_label(rows, a)) for a in runs]:
        sentences.append(_convergence_in_h(rows, column, label) + ".")
    for axis in axes:
        runs = rev.get(axis)
        if runs:
            sentences.append(_convergence_in_size(runs, axis, rev_resolution) + ".")
    if not rev:
        sentences.append("Convergence in size: no representative-volume runs (subvolumes.rev_edges: []).")
    used = max(len(fit.h) for fit in fits.values())
    sentences.append("h → 0: " + (METHOD + " (the power law where the three values are "
                                  "monotonic in h)" if used >= 3 else
                                  next(fit.note for fit in fits.values() if len(fit.h) == used))
                     + ".")
    if reference:
        sentences.append(_against_reference(last, axes, reference))
    return (f"<h4>Variant {html.escape(variant)}</h4>"
            "<table class='headline' style='border-collapse:collapse;font:12px sans-serif' "
            f"border='1' cellpadding='3'><thead>{header}</thead><tbody>{''.join(body)}</tbody></table>"
            "<ul style='font:13px sans-serif'>" + "".join(f"<li>{s}</li>" for s in sentences) + "</ul>")


def headline(rows, rev, flow_region=None, rev_resolution="", reference=None):
    """The first page as an HTML fragment (see the module)."""
    return "".join(variant_section(v, by_resolution(rows, v), rev.get(v, {}), flow_region,
                                   rev_resolution, reference)
                   for v in variants(rows)) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("summary", help="summary.tsv")
    parser.add_argument("--rev", nargs="*", default=[], help="VARIANT:EDGE:AXIS=permeability.json")
    parser.add_argument("--rev-resolution", default="")
    parser.add_argument("--flow-region", type=float, nargs=6)
    parser.add_argument("--reference", default="null", help="report.reference as JSON")
    parser.add_argument("-o", "--output", required=True)
    args = parser.parse_args()
    text = headline(read_rows(args.summary), read_rev(args.rev), args.flow_region,
                    args.rev_resolution, json.loads(args.reference))
    with open(args.output, "w") as fh:  # one line: the front page embeds it in an rst directive
        fh.write(" ".join(text.split("\n")).strip() + "\n")


if __name__ == "__main__":
    main()
