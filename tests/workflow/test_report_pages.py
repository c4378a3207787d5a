"""The report's first page and summary table, from a small synthetic set of stage outputs:
the numbers on the page are those of the inputs and every run is labelled with its state."""
import csv
import json
import math
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCRIPTS = REPO / "workflow" / "scripts"
sys.path.insert(0, str(SCRIPTS))

from report_tables import lbm_state  # noqa: E402


class Cells(HTMLParser):
    """The cells of every table row: (text, data-value, data-state)."""

    def __init__(self):
        super().__init__()
        self.rows, self._cell = [], None

    def handle_starttag(self, tag, attrs):
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = [dict(attrs), ""]

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1] += data

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            attrs, text = self._cell
            self.rows[-1].append((text.strip(), attrs.get("data-value"), attrs.get("data-state")))
            self._cell = None


ANALYSIS = {  # h -> (porosity, specific surface, Euler density), made up
    4.0: (0.4012, 0.0691, -7.15e-05),
    2.0: (0.3991, 0.0823, -1.99e-04),
    1.0: (0.3987, 0.0904, -3.39e-04),
}
PERMEABILITY = {  # (h, axis) -> (k_darcy, converged, percolating, steps)
    (4.0, "x"): (0.914, True, True, 700), (4.0, "y"): (0.0, True, False, 0),
    (2.0, "x"): (0.620, True, True, 800), (2.0, "y"): (0.701, True, True, 900),
    (1.0, "x"): (0.576, False, True, 5000), (1.0, "y"): (0.655, True, True, 1200),
}
STATES = {(4.0, "y"): "not percolating", (1.0, "x"): "step cap"}


def _run(script, *args):
    result = subprocess.run([sys.executable, str(SCRIPTS / script), *map(str, args)],
                            capture_output=True, text=True, env={"PYTHONPATH": str(REPO)})
    assert result.returncode == 0, result.stderr


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pages")
    pairs = [f"surface:base={tmp / 'surface.json'}"]
    (tmp / "surface.json").write_text(json.dumps({"specific_surface": 0.0978, "area": 1.0}))
    for h, (phi, surface, euler) in ANALYSIS.items():
        path = tmp / f"analysis_{h:g}.json"
        path.write_text(json.dumps({"voxel_size": h, "porosity": phi, "mf_specific_surface": surface,
                                    "mf_euler_density": euler, "solid_fraction_continuum": 0.60125,
                                    "nx": int(200 / h), "percolating_x": 1}))
        pairs.append(f"analysis:base:{h:g}={path}")
    for (h, axis), (k, converged, percolating, steps) in PERMEABILITY.items():
        path = tmp / f"permeability_{h:g}_{axis}.json"
        path.write_text(json.dumps({"axis": axis, "voxel_size": h, "k_darcy": k, "converged": converged,
                                    "percolating": percolating, "steps": steps, "porosity": 0.36,
                                    "tortuosity": 1.2 if percolating else math.nan}))
        pairs.append(f"permeability:base:{h:g}:{axis}={path}")
    _run("summary.py", *pairs, "--tsv", tmp / "summary.tsv", "--html", tmp / "summary.html")
    rev = []
    for edge, k in ((32, 0.70), (64, 0.576), (128, 0.560)):
        path = tmp / f"rev_{edge}.json"
        path.write_text(json.dumps({"k_darcy": k, "porosity": 0.36, "converged": True,
                                    "percolating": True}))
        rev.append(f"base:{edge}:x={path}")
    _run("headline.py", tmp / "summary.tsv", "--rev", *rev, "--rev-resolution", "1",
         "--flow-region", 0, 0, 0, 64, 64, 64, "-o", tmp / "headline.html")
    return tmp


def _headline_rows(pages):
    parser = Cells()
    parser.feed((pages / "headline.html").read_text())
    return parser.rows


def test_the_headline_numbers_are_those_of_the_inputs(pages):
    header, *rows = _headline_rows(pages)
    assert [c[0] for c in header] == ["h (µm)", "porosity φ", "specific surface SV (1/µm)",
                                      "Euler density χV (1/µm³)", "kx (D)", "ky (D)"]
    by_h = {float(r[0][1]): r for r in rows if r[0][1] is not None}
    assert sorted(by_h) == sorted(ANALYSIS)
    for h, (phi, surface, euler) in ANALYSIS.items():
        cells = by_h[h]
        assert [float(c[1]) for c in cells[1:4]] == [phi, surface, euler]
        assert cells[1][0] == f"{phi:.4g}"  # the text shows the value, rounded
        for column, axis in ((4, "x"), (5, "y")):
            k, *_ = PERMEABILITY[(h, axis)]
            assert float(cells[column][1]) == k
            state = STATES.get((h, axis), "converged")
            assert cells[column][2] == state and f"({state})" in cells[column][0]
    continuum = next(r for r in rows if r[0][0] == "continuum")
    assert float(continuum[1][1]) == pytest.approx(1 - 0.60125, abs=1e-15)
    assert float(continuum[2][1]) == 0.0978
    extrapolated = next(r for r in rows if r[0][0] == "h → 0")
    assert "±" in extrapolated[1][0]


def test_the_page_says_which_runs_did_not_converge_and_what_is_converged(pages):
    text = (pages / "headline.html").read_text()
    assert "h = 1 µm along x: step cap" in text and "h = 4 µm along y: not percolating" in text
    assert "(of 6 runs)" in text
    assert "flow sub-volume [0, 0, 0]–[64, 64, 64] µm" in text
    # porosity 0.3991 -> 0.3987 (0.1 %): converged; k_x 0.620 -> 0.576 (7.6 %): not
    assert "porosity φ: converged in h (changes by 0.1 %" in text
    assert "k<sub>x</sub>: NOT converged in h (changes by 7.64 %" in text
    # the largest cubes: 0.576 -> 0.560 (2.9 %)
    assert "converged in size (changes by 2.86 % from 64 to 128 µm" in text


def test_lbm_states():
    assert lbm_state({"k_darcy_x": "nan", "converged_x": "False"}, "x") == "diverged"
    assert lbm_state({"k_darcy_x": "1.0", "converged_x": "True", "percolating_x": "True"}, "x") == "converged"
    assert lbm_state({}, "x") == "not run"


def test_the_summary_table_puts_the_key_columns_first(pages):
    with open(pages / "summary.tsv", newline="") as fh:
        header = next(csv.reader(fh, delimiter="\t"))
    assert header[:7] == ["variant", "voxel_size", "porosity", "solid_fraction_continuum",
                          "mf_specific_surface", "specific_surface_continuum", "mf_euler_density"]
    assert header[7:11] == ["k_darcy_x", "k_darcy_y", "converged_x", "converged_y"]
    assert header.index("steps_x") > header.index("tortuosity_y")


def test_a_second_bounce_back_scheme_gets_its_own_k_columns_and_lines(tmp_path):
    """k of the study's scheme (bouzidi) and of halfway beside it: the summary holds both,
    the first page labels each column with its scheme, names the run that did not converge,
    and the figure against h draws both."""
    pairs = []
    for h, (phi, surface, euler) in ANALYSIS.items():
        path = tmp_path / f"analysis_{h:g}.json"
        path.write_text(json.dumps({"voxel_size": h, "porosity": phi, "mf_specific_surface": surface,
                                    "mf_euler_density": euler}))
        pairs.append(f"analysis:base:{h:g}={path}")
        for scheme, k in (("bouzidi", 0.50 + h / 10), ("halfway", 0.45 + h / 10)):
            path = tmp_path / f"permeability_{h:g}_{scheme}.json"
            path.write_text(json.dumps({"axis": "x", "voxel_size": h, "k_darcy": k, "percolating": True,
                                        "converged": not (scheme == "halfway" and h == 1.0),
                                        "lbm_bounce_back": scheme}))
            pairs.append(f"permeability:base:{h:g}:x{':halfway' if scheme == 'halfway' else ''}={path}")
    _run("summary.py", *pairs, "--tsv", tmp_path / "summary.tsv", "--html", tmp_path / "summary.html")
    with open(tmp_path / "summary.tsv", newline="") as fh:
        header = next(csv.reader(fh, delimiter="\t"))
    assert header[5:7] == ["k_darcy_x", "k_darcy_x_halfway"]
    _run("headline.py", tmp_path / "summary.tsv", "-o", tmp_path / "headline.html")
    parser = Cells()
    parser.feed((tmp_path / "headline.html").read_text())
    titles, *rows = parser.rows
    assert [c[0] for c in titles][-1] == "kx (D)bouzidi; below: halfway"  # one column per axis
    by_h = {float(r[0][1]): r for r in rows if r[0][1] is not None}
    text = (tmp_path / "headline.html").read_text()
    beside = re.findall(r"<small data-scheme='halfway' data-value='([^']+)'(?: data-state='([^']+)')?>", text)
    for (h, cells), (value, state) in zip(sorted(by_h.items(), reverse=True), beside):
        assert float(cells[-1][1]) == 0.50 + h / 10  # bouzidi, the study's scheme
        assert float(value) == 0.45 + h / 10 and state == ("step cap" if h == 1.0 else "converged")
    assert len(beside) == len(ANALYSIS) + 1  # and its extrapolation to h -> 0
    assert "h = 1 µm along x (halfway): step cap (of 6 runs)" in text
    assert "k<sub>x</sub> halfway: " in text
    _run("plot_vs_resolution.py", tmp_path / "summary.tsv", "-o", tmp_path / "vs_h.png")
    assert (tmp_path / "vs_h.png").stat().st_size > 10_000
