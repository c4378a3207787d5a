"""The Snakemake workflow: lint, whole-DAG dry runs, config rejection, a tiny study end to end.

Every case runs Snakemake in a subprocess, exactly as a user would, with the venv's
``bin`` first on PATH (the rules call ``python`` and ``mpiexec``).
"""
import csv
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from lbm.io import read_flow
from voxelize.io import read_image

REPO = Path(__file__).resolve().parents[2]
SNAKEFILE = REPO / "Snakefile"
TINY = REPO / ".test" / "config" / "config.yaml"
BIN = Path(sys.executable).parent


def snakemake(*args, cwd=REPO, timeout=120):
    """Run ``python -m snakemake ARGS`` in ``cwd``; return the completed process. The jobs
    import the packages of this checkout (PYTHONPATH), whichever one the venv installed."""
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
               PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(SNAKEFILE), *args],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def job_counts(output):
    """The 'Job stats' table of a dry run as {rule: count}."""
    table = output.split("Job stats:", 1)[1].split("\n\n", 1)[0]
    return {m.group(1): int(m.group(2))
            for m in re.finditer(r"^(\w+)\s+(\d+)$", table, flags=re.M) if m.group(1) != "total"}


def expected_counts(study):
    """Job counts computed independently from a study file: variants x resolutions x axes."""
    sweeps = study.get("sweeps", {})
    sizes = [len(sweeps["seed"])] if "seed" in sweeps else []
    sigma = sweeps.get("sigma_max")
    sizes += [len(sigma)] if isinstance(sigma, list) else [len(v) for v in (sigma or {}).values()]
    sizes += [len(sweeps["protocol"])] if "protocol" in sweeps else []
    variants = math.prod(sizes)
    voxel_sizes = study["voxelize"]["voxel_size"]
    resolutions = len(voxel_sizes) if isinstance(voxel_sizes, list) else 1
    axes = study["lbm"].get("axis", ["x"])
    axes = len(axes) if isinstance(axes, list) else 1
    images = variants * resolutions
    counts = {"packing_config": variants, "stage_config": 3, "pack": variants,
              "plot_packing": variants, "render_packing": variants,
              "render_pore_space": variants, "voxelize": images, "analyse": images,
              "plot_analysis": images, "permeability": images * axes - variants,
              "permeability_with_flow": variants, "render_flow": variants, "summary": 1,
              "plot_vs_resolution": 1, "provenance": 1, "packing_convergence": 1,
              "headline": 1, "all": 1}
    if not study["voxelize"].get("region"):  # the exact surface of the spheres, per variant
        counts["continuum_surface"] = variants
    flow = study.get("subvolumes", {}).get("flow")
    if flow:
        counts["voxelize_flow_subvolume"] = images
    schemes = study["lbm"].get("bounce_back", [])
    if isinstance(schemes, list) and len(schemes) > 1:  # each further one beside the first
        counts["permeability_bounce_back"] = images * axes * (len(schemes) - 1)
    # representative volume: by default three cubes, one of which is the flow sub-volume
    # (or the whole image) and reuses its run; none when the box shrinks and no
    # voxelize.region is given (the image is known only after the packing)
    box_shrinks = any((stage.get("compaction") or {}).get("mode") == "box"
                      for stage in study["packing"].get("protocol", []))
    if not box_shrinks or study["voxelize"].get("region"):
        counts["plot_representative_volume"] = 1
        counts["rev_subvolume"] = 2 * variants
        counts["rev_permeability"] = 2 * variants * axes
    return counts


def load_study(path):
    study = yaml.safe_load(Path(path).read_text())
    if isinstance(study["packing"], str):
        study["packing"] = yaml.safe_load((REPO / study["packing"]).read_text())["packing"]
    return study


def test_lint_is_clean():
    result = snakemake("--lint")
    assert result.returncode == 0, result.stderr + result.stdout
    assert "Lints for" not in result.stdout + result.stderr


@pytest.mark.parametrize("config_file", ["config/config.yaml", "config/paper.yaml",
                                         "config/paper_small.yaml", ".test/config/config.yaml"])
def test_dry_run_builds_the_whole_dag(config_file, tmp_path):
    result = snakemake("--dry-run", "--configfile", str(REPO / config_file), cwd=tmp_path)
    assert result.returncode == 0, result.stderr + result.stdout
    assert job_counts(result.stdout) == expected_counts(load_study(REPO / config_file))


@pytest.mark.parametrize("config_file", ["paper.yaml", "packing_1e7.yaml"])
def test_cluster_study_on_slurm_launches_the_packer_through_srun(config_file, tmp_path):
    """The paper study (10⁶ spheres) and 10⁷ spheres on 64 ranks, dry-run with the profile."""
    pytest.importorskip("snakemake_executor_plugin_slurm")
    result = snakemake("--dry-run", "--workflow-profile", str(REPO / "profiles" / "slurm"),
                       "--configfile", str(REPO / "config" / config_file), cwd=tmp_path)
    assert result.returncode == 0, result.stderr + result.stdout
    study = load_study(REPO / "config" / config_file)
    tasks = study["resources"]["pack"]["tasks"]
    pack_lines = [line for line in result.stdout.splitlines() if "-m packing" in line]
    assert pack_lines and all(f"srun -n {tasks} python -m mpi4py -m packing" in line
                              for line in pack_lines)
    per_rank = study["resources"]["pack"]["threads_per_task"]
    assert all(f"NUMBA_NUM_THREADS={per_rank} " in line for line in pack_lines)


def _tiny_study(**changes):
    """The tiny study with dotted-key changes applied (value None deletes the key)."""
    study = yaml.safe_load(TINY.read_text())
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        node = study
        for part in parents:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(last)
        else:
            node[last] = value
    return study


@pytest.mark.parametrize("changes, message", [
    ({"study": "two words"}, "study: got 'two words'; allowed: a string matching"),
    pytest.param({"lbmm": {}}, "lbmm: got {}; allowed: one of the known keys", marks=pytest.mark.slow),
    pytest.param({"packing": None}, "image: got None; allowed: exactly one of packing: (spheres to pack",
                 marks=pytest.mark.slow),
    pytest.param({"sweeps.seed": [1, -2]}, "sweeps.seed[1]: got -2; allowed: a number >= 0", marks=pytest.mark.slow),
    pytest.param({"sweeps.sigma_max": [0.05, 1.5]},
                 "sweeps.sigma_max[1]: got 1.5; allowed: a number <= 1", marks=pytest.mark.slow),
    ({"sweeps.sigma_max": {"boulders": [0.1]}},
     "sweeps.sigma_max.boulders: got [0.1]; allowed: a sphere type of packing.types: grains, fines"),
    pytest.param({"resources.pack.tasks": 0}, "resources.pack.tasks: got 0; allowed: a number >= 1",
                 marks=pytest.mark.slow),
    pytest.param({"subvolumes.flow": [0, 0, 0, 10, -5, 10]},
     "subvolumes.flow: got [0, 0, 0, 10, -5, 10]; allowed: [x0, y0, z0, x1, y1, z1] in µm with x1 > x0",
     marks=pytest.mark.slow),
    ({"report.render_resolution": 3.0},
     "report.render_resolution: got 3.0; allowed: null or one of voxelize.voxel_size"),
    ({"packing.types.grains.sigma_max": 2.0}, "packing.types.grains.sigma_max: got 2.0; allowed:"),
    pytest.param({"sweeps.protocol": {"bad": [{"name": "x", "max_stepz": 3}]}},
     "packing.protocol[0].max_stepz (in sweep variant protocol-bad): got 3", marks=pytest.mark.slow),
    pytest.param({"voxelize.voxel_size": [-1.0]}, "voxelize.voxel_size", marks=pytest.mark.slow),
    pytest.param({"analysis.no_such_key": 1}, "analysis.no_such_key: got 1", marks=pytest.mark.slow),
    pytest.param({"analysis.measures": ["porosity", "s2"]},
     "analysis.measures: got ['porosity', 's2']; allowed: a list including porosity, s2, chords, psd",
     marks=pytest.mark.slow),
    ({"lbm.tolerance": -1.0}, "lbm.tolerance: got -1.0"),
    ({"lbm.bounce_back": ["halfway", "halfway"]},
     "lbm.bounce_back: got ['halfway', 'halfway']; allowed: distinct schemes"),
    pytest.param({"lbm.bounce_back": ["halfway", "bounzidi"]}, "lbm.bounce_back: got 'bounzidi'",
                 marks=pytest.mark.slow),
    pytest.param({"lbm.bounce_back": []}, "lbm.bounce_back: got []; allowed: a no-slip scheme or a "
                 "non-empty list", marks=pytest.mark.slow),
    # whole-study geometry: each passed the dry run once and failed only after the packer ran
    ({"voxelize.voxel_size": [50.0]},
     "voxelize.voxel_size: got 50.0; allowed: at most the region's smallest edge 40.0 µm"),
    ({"subvolumes.flow": [0, 0, 0, 1, 1, 1]},
     "subvolumes.flow: got [0, 0, 0, 1, 1, 1]; allowed: a sub-volume the voxelizer can image at h = 2 µm"),
    pytest.param({"subvolumes.flow": [0, 0, 0, 2, 2, 2]},
     "subvolumes.flow: got [0, 0, 0, 2, 2, 2]; allowed: at least 2 voxels along the flow axis x",
     marks=pytest.mark.slow),
    pytest.param({"subvolumes.flow": [0, 0, 0, 8, 8, 8], "resources.lbm.tasks": 4},
     "allowed: at least 8 voxels along the flow axis x (2 per LBM rank", marks=pytest.mark.slow),
    ({"voxelize.voxel_size": [3.0]}, "voxelize.voxel_size: got 3.0; allowed: a voxel size that "
     "divides every edge of the box ([40.0, 40.0, 40.0] µm; h = 3 µm leaves 1 µm of axis x), "
     "or voxelize.crop: true"),
    pytest.param({"voxelize.region": [0, 0, 0, 30, 30, 30], "voxelize.voxel_size": [4.0]},
     "leaves 2 µm of axis x", marks=pytest.mark.slow),
    pytest.param({"packing.walls": ["z"], "voxelize.region": [0, 0, -4, 40, 40, 36]},
     "voxelize.region: got [0.0, 0.0, -4.0, 40.0, 40.0, 36.0]; allowed: a sub-box of [0, box] "
     "along the non-periodic axis z", marks=pytest.mark.slow),
    pytest.param({"packing.walls": ["z"], "subvolumes.flow": [0, 0, 30, 10, 10, 50]},
     "subvolumes.flow: got [0, 0, 30, 10, 10, 50]; allowed: a sub-volume the voxelizer can image "
     "at h = 2 µm: voxelize.region a sub-box of [0, box] along the non-periodic axis z",
     marks=pytest.mark.slow),
    pytest.param({"packing.protocol": [{"name": "squeeze",
                                        "compaction": {"mode": "box", "target_solid_fraction": 0.4}}]},
     "voxelize.crop: got False; allowed: true: packing.protocol[0] shrinks the box", marks=pytest.mark.slow),
    pytest.param({"voxelize.voxel_size": [0.05]}, "voxelize.voxel_size: got 0.05; allowed: a voxel size whose "
     "image ((800, 800, 800) voxels) the analysis can handle within its budget of 3.91 GiB",
     marks=pytest.mark.slow),
    ({"subvolumes.rev_resolution": 3.0},
     "subvolumes.rev_resolution: got 3.0; allowed: null or one of the study's voxel sizes: 2, 1"),
    pytest.param({"subvolumes.rev_edges": [0.5, 20]},
     "subvolumes.rev_edges: got [0.5, 20.0]; allowed: edges whose cubes [0.0, 0.0, 0.0, 0.5, 0.5, 0.5] µm "
     "can be imaged at h = 1 µm", marks=pytest.mark.slow),
    pytest.param({"packing.types.grains.count": 400},
     "packing.types: got {'grains': 400, 'fines': 250}; allowed: spheres the box can hold", marks=pytest.mark.slow),
])
def test_invalid_configs_are_rejected_before_any_job(changes, message, tmp_path):
    """One fast case per kind (schema, sweeps, workflow consistency, two stage sections);
    the other cases are marked slow (each is a Snakemake start, ~2 s)."""
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(_tiny_study(**changes), sort_keys=False))
    result = snakemake("--dry-run", "--configfile", str(bad), cwd=tmp_path)
    assert result.returncode != 0
    assert "ConfigError" in result.stderr + result.stdout
    assert message in result.stderr + result.stdout
    assert not (tmp_path / "results").exists()


def test_a_section_given_twice_in_the_study_file_fails_the_dry_run(tmp_path):
    """Snakemake's own loader keeps the second `voxelize:`; the workflow reads the file again
    strictly and refuses it, naming the file, the line and the key."""
    study = tmp_path / "study.yaml"
    text = TINY.read_text()
    study.write_text(text + "voxelize:\n  voxel_size: [4.0]\n")
    line = len(text.splitlines()) + 1
    result = snakemake("--dry-run", "--configfile", str(study), cwd=tmp_path)
    assert result.returncode != 0
    assert f"{study}:{line}: the key 'voxelize' is given twice" in result.stderr + result.stdout
    assert not (tmp_path / "results").exists()


def test_voxelize_crop_lets_a_voxel_size_that_does_not_divide_the_box_through(tmp_path):
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(_tiny_study(**{"voxelize.voxel_size": [3.0],
                                                   "voxelize.crop": True}), sort_keys=False))
    result = snakemake("--dry-run", "--configfile", str(study), cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "results/tiny/base/h3/image.h5" in result.stdout


def test_an_unconverged_packing_stops_the_study_at_pack(tmp_path):
    study = _tiny_study(**{"packing.engine.max_steps": 30})
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study, sort_keys=False))
    result = snakemake("--cores", "1", "--configfile", "study.yaml", cwd=tmp_path, timeout=300)
    assert result.returncode != 0
    base = tmp_path / "results" / "tiny" / "base"
    log = (tmp_path / "logs" / "tiny" / "base" / "pack.log").read_text()
    assert "packing: error: the packing did not converge" in log and "ended by max_steps" in log
    assert (base / "packing.unconverged.h5").exists()
    assert not (base / "packing.h5").exists() and not list(base.glob("h*/image.h5"))


def _summary_rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh, delimiter="\t"))


def test_tiny_study_end_to_end(tmp_path):
    shutil.copy(TINY, tmp_path / "study.yaml")
    result = snakemake("--cores", "2", "--configfile", "study.yaml", cwd=tmp_path, timeout=600)
    assert result.returncode == 0, result.stderr[-5000:]
    study = load_study(TINY)
    name = study["study"]
    results = tmp_path / "results" / name
    rows = _summary_rows(results / "summary.tsv")
    voxel_sizes = sorted(study["voxelize"]["voxel_size"], reverse=True)
    assert [float(r["voxel_size"]) for r in rows] == voxel_sizes
    assert all(r["packing_converged"] == "True" and r["packing_accepted_unconverged"] == "False"
               and r["packing_termination"] == "converged" for r in rows)
    continuum = []  # (value, standard error) of each image: one packing, one continuum value
    for row in rows:
        h = float(row["voxel_size"])
        image = read_image(results / "base" / f"h{h:g}" / "image.h5")
        image_fraction = float(image.solid.mean())
        assert math.isclose(float(image.attrs["solid_fraction_voxels"]), image_fraction, abs_tol=1e-12)
        continuum.append((float(image.attrs["solid_fraction_continuum"]),
                          float(image.attrs["solid_fraction_continuum_error"])))
        assert math.isclose(float(row["solid_fraction_continuum"]), continuum[-1][0], rel_tol=1e-12)
        # the analysis saw the same image
        assert math.isclose(float(row["porosity"]), 1 - image_fraction, abs_tol=1e-9)
        # a voxel is misclassified only within sqrt(3)/2 h of a sphere surface, so the
        # voxel and continuum solid fractions differ by less than that shell's volume
        surface = float(row["mf_specific_surface"])
        assert surface > 0
        assert abs(image_fraction - float(row["solid_fraction_continuum"])) < math.sqrt(3) * h * surface
        for axis in study["lbm"]["axis"]:
            permeability = json.loads((results / "base" / f"h{h:g}" / f"permeability_{axis}.json").read_text())
            assert permeability["axis"] == axis and math.isclose(permeability["voxel_size"], h)
            assert 0 < permeability["k_m2"] < 1e-9 and math.isfinite(permeability["k_darcy"])
            assert math.isclose(permeability["k_darcy"], permeability["k_m2"] / 9.869233e-13, rel_tol=1e-3)
            assert math.isclose(float(row[f"k_darcy_{axis}"]), permeability["k_darcy"], rel_tol=1e-6)
            assert 0 < permeability["porosity"] <= 1
    (first, first_error), *others = continuum
    assert 0.05 < first < 0.8
    for value, error in others:
        assert abs(value - first) <= 4 * math.hypot(error, first_error), continuum

    report = snakemake("--cores", "1", "--configfile", "study.yaml", "--report", "report.html",
                       cwd=tmp_path, timeout=300)
    assert report.returncode == 0, report.stderr[-5000:]
    html = (tmp_path / "report.html").read_text(errors="replace")
    for figure in ("size_distribution.png", "convergence.png", "slices.png", "analysis_s2.png",
                   "analysis_chords.png", "analysis_psd.png", "vs_resolution.png",
                   "packing.png", "summary.html", "provenance.html", "packing_convergence.html",
                   "headline.html", "representative_volume.png"):
        assert figure in html, figure
    # one velocity field per variant, at the rendered resolution along the first axis, with
    # its sidecar and its rendering in the report
    h_flow = f"{float(study['report'].get('render_resolution') or max(voxel_sizes)):g}"
    axis = study["lbm"]["axis"][0]
    velocity, attrs = read_flow(results / "base" / f"h{h_flow}" / f"flow_{axis}.h5")
    assert velocity.shape[0] == 3 and attrs["axis"] == axis and np.abs(velocity).max() > 0
    assert (results / "base" / f"h{h_flow}" / f"flow_{axis}.xdmf").exists()
    assert f"flow_h{h_flow}_{axis}.png" in html
    # the first page opens with the headline table, read from the rule's output
    headline = (results / "headline.html").read_text()
    assert "k is computed in the whole image" in headline and "k is computed in the whole image" in html
    assert html.index("Headline numbers") < html.index("Convergence of the packings")
    surface = json.loads((results / "base" / "continuum_surface.json").read_text())
    assert surface["specific_surface"] > float(rows[0]["mf_specific_surface"])  # coarse h loses surface
    assert [float(r["specific_surface_continuum"]) for r in rows] == [surface["specific_surface"]] * len(rows)
    # the front page carries the packing convergence table, read from the rule's output
    table = (results / "packing_convergence.html").read_text()
    assert "<td>base</td><td>yes</td><td>no</td><td>100.00%</td><td></td><td>converged</td>" in table
    assert "last stage ended by" in html and "100.00%" in html
    assert "wrote" in (tmp_path / "logs" / name / "base" / "pack.log").read_text()
    # nothing of the fault tolerance is left after success: checkpoints, partial results, temporaries
    assert not [p for p in (tmp_path / "checkpoints").rglob("*") if p.is_file()]
    assert not [p for p in tmp_path.rglob(".*") if ".partial" in p.name or ".tmp-" in p.name]


def test_sweeps_make_one_variant_per_combination_with_the_values_applied(tmp_path):
    study = _tiny_study(**{"sweeps.seed": [4, 5], "sweeps.sigma_max": {"fines": [0.01, 0.03]}})
    (tmp_path / "sweep.yaml").write_text(yaml.safe_dump(study, sort_keys=False))
    variants = [f"seed{s}_smax-fines{v}" for s in (4, 5) for v in (0.01, 0.03)]
    targets = [f"results/tiny/{v}/config/packing.yaml" for v in variants]
    result = snakemake("--cores", "1", *targets, "--configfile", "sweep.yaml", cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    for variant in variants:
        seed, sigma = re.fullmatch(r"seed(\d+)_smax-fines([\d.]+)", variant).groups()
        packing = yaml.safe_load((tmp_path / f"results/tiny/{variant}/config/packing.yaml").read_text())["packing"]
        assert packing["seed"] == int(seed)
        assert packing["types"]["fines"]["sigma_max"] == float(sigma)
        assert packing["types"]["grains"]["sigma_max"] == study["packing"]["types"]["grains"]["sigma_max"]
        assert list(packing["types"]) == ["grains", "fines"]  # type order = label order, kept
    dry = snakemake("--dry-run", "--configfile", "sweep.yaml", cwd=tmp_path)
    assert job_counts(dry.stdout)["pack"] == 4 and job_counts(dry.stdout)["voxelize"] == 8


@pytest.mark.slow
@pytest.mark.mpi
def test_lbm_rule_on_two_mpi_ranks_gives_the_one_rank_permeability(tmp_path):
    permeability = {}
    for tasks in (1, 2):
        folder = tmp_path / f"ranks{tasks}"
        folder.mkdir()
        study = _tiny_study(**{"resources.lbm": {"tasks": tasks, "threads_per_task": 1}})
        (folder / "study.yaml").write_text(yaml.safe_dump(study, sort_keys=False))
        target = "results/tiny/base/h2/permeability_x.json"
        result = snakemake("--cores", "2", target, "--configfile", "study.yaml", cwd=folder, timeout=600)
        assert result.returncode == 0, result.stderr[-3000:]
        assert f"mpiexec -n {tasks} python -m mpi4py -m lbm" in result.stdout + result.stderr
        permeability[tasks] = json.loads((folder / target).read_text())
    assert permeability[2]["lbm_ranks"] == 2
    assert math.isclose(permeability[2]["k_m2"], permeability[1]["k_m2"], rel_tol=1e-9)


def test_a_study_file_replaces_the_default_study_and_an_overlay_extends_it(tmp_path):
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "config.yaml").write_text(yaml.safe_dump(_tiny_study(), sort_keys=False))
    other = _tiny_study(study="other")
    other["packing"]["types"] = {"spheres": {"count": 50, "radius": 3.0}}
    (tmp_path / "other.yaml").write_text(yaml.safe_dump(other, sort_keys=False))
    replaced = snakemake("--cores", "1", "results/other/base/config/packing.yaml",
                         "--configfile", "other.yaml", cwd=tmp_path)
    assert replaced.returncode == 0, replaced.stderr[-3000:]
    packing = yaml.safe_load((tmp_path / "results/other/base/config/packing.yaml").read_text())
    assert list(packing["packing"]["types"]) == ["spheres"]  # not merged with grains, fines
    (tmp_path / "overlay.yaml").write_text(yaml.safe_dump({"voxelize": {"voxel_size": [2.0]}}))
    overlaid = snakemake("--dry-run", "--configfile", "overlay.yaml", cwd=tmp_path)
    assert overlaid.returncode == 0, overlaid.stderr[-3000:]
    counts = job_counts(overlaid.stdout)
    assert counts["voxelize"] == 1 and "results/tiny/base/h2/image.h5" in overlaid.stdout


@pytest.mark.parametrize("bounce_back", [pytest.param("halfway", marks=pytest.mark.slow), "bouzidi"])
def test_long_jobs_run_resumable_and_interpolated_bounce_back_gets_the_packing(tmp_path, bounce_back):
    """pack and permeability run through scripts/resumable.py with a checkpoint folder of
    their own; the LBM gets --packing (and the packing as input) for interpolated bounce-back."""
    study = _tiny_study(**{"lbm.bounce_back": bounce_back})
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study, sort_keys=False))
    result = snakemake("--dry-run", "--printshellcmds", "--configfile", "study.yaml", cwd=tmp_path)
    assert result.returncode == 0, result.stderr + result.stdout
    commands = [line for line in result.stdout.splitlines() if "resumable.py" in line]
    pack = [c for c in commands if "-m packing" in c]
    lbm = [c for c in commands if "-m lbm" in c and "/rev" not in c]
    cubes = [c for c in commands if "-m lbm" in c and "/rev" in c]  # representative volume
    assert len(pack) == 1
    assert "resumable.py --keep-root checkpoints checkpoints/tiny/base/pack/checkpoint.h5 --" in pack[0]
    assert len(lbm) == 2 and len(cubes) == 2
    for h, command in zip(("2", "1"), sorted(lbm, reverse=True)):
        assert f"checkpoints/tiny/base/h{h}/permeability_x/checkpoint.h5" in command
        assert ("--packing results/tiny/base/packing.h5" in command) == (bounce_back != "halfway")
    for command in cubes:  # at the finest h, each with a checkpoint of its own
        assert "checkpoints/tiny/base/h1/rev" in command and "/permeability_x/checkpoint.h5" in command
        assert ("--packing results/tiny/base/packing.h5" in command) == (bounce_back != "halfway")
    section = next(line for line in result.stdout.splitlines() if "write_section.py" in line and '"lbm"' in line)
    lbm_config = json.loads(section.split("write_section.py ", 1)[1].split(" -o ")[0].strip("'"))["lbm"]
    assert lbm_config["checkpoint_every"] == 1000  # the workflow's default (the CLI's is 0)
    assert lbm_config["bounce_back"] == bounce_back


def test_a_second_bounce_back_scheme_runs_on_the_same_flow_images_beside_the_first(tmp_path):
    """lbm.bounce_back [bouzidi, halfway]: the study's runs use the first scheme (lbm.yaml),
    each axis and h also runs halfway on the same flow image into bounce_back_halfway/, with a
    checkpoint of its own, and the summary reads both."""
    study = _tiny_study(**{"lbm.bounce_back": ["bouzidi", "halfway"]})
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study, sort_keys=False))
    result = snakemake("--dry-run", "--printshellcmds", "--configfile", "study.yaml", cwd=tmp_path)
    assert result.returncode == 0, result.stderr + result.stdout
    lbm = [line for line in result.stdout.splitlines() if "-m lbm" in line and "/rev" not in line]
    beside = [c for c in lbm if "--bounce-back" in c]
    assert len(lbm) == 4 and len(beside) == 2
    for h in ("2", "1"):
        command = next(c for c in beside if f"results/tiny/base/h{h}/image.h5" in c)
        assert "--bounce-back halfway" in command
        assert f"-o results/tiny/base/h{h}/bounce_back_halfway/permeability_x.json" in command
        assert f"checkpoints/tiny/base/h{h}/bounce_back_halfway/permeability_x/checkpoint.h5" in command
    for command in lbm:  # bouzidi needs the spheres, halfway not
        assert ("--packing results/tiny/base/packing.h5" in command) == ("--bounce-back" not in command)
    section = next(line for line in result.stdout.splitlines() if "write_section.py" in line and '"lbm"' in line)
    assert json.loads(section.split("write_section.py ", 1)[1].split(" -o ")[0].strip("'"))["lbm"][
        "bounce_back"] == "bouzidi"
    summary = next(line for line in result.stdout.splitlines() if "summary.py" in line)
    assert "permeability:base:1:x:halfway=results/tiny/base/h1/bounce_back_halfway/permeability_x.json" in summary


def test_image_study_end_to_end(tmp_path):
    """A study whose input is a scan (image:), not a packing: the scan and its coarsened copy
    are imported, analysed and flowed through; no packing job runs."""
    rng = np.random.default_rng(7)
    grid = np.indices((24, 24, 24)).reshape(3, -1).T + 0.5
    centres = rng.uniform(0, 24, size=(40, 3))
    gaps = np.abs(grid[:, None, :] - centres[None, :, :])
    gaps = np.minimum(gaps, 24 - gaps)  # periodic
    solid = ((gaps ** 2).sum(axis=2) < 3.0 ** 2).any(axis=1).reshape(24, 24, 24)
    np.save(tmp_path / "scan.npy", np.where(solid, 200, 10).astype(np.uint8))
    study = {"study": "scan", "image": {"path": "scan.npy", "voxel_size": 2.0,
                                        "pore": {"below": 100}, "periodic": True, "coarsen": [2]},
             "analysis": {}, "lbm": {"axis": ["x"], "tolerance": 1.0e-3, "max_steps": 3000},
             # one cube of half the scan (the default's quarter, 6³ voxels, can hold no solid)
             "subvolumes": {"rev_edges": [24, 48]},
             "report": {"window_size": [320, 240]},
             "resources": {"voxelize": {"threads": 1}, "analysis": {"threads": 1},
                           "lbm": {"tasks": 1, "threads_per_task": 1}, "plots": {"threads": 1}}}
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study))
    dry = snakemake("--dry-run", "--configfile", "study.yaml", cwd=tmp_path)
    assert dry.returncode == 0, dry.stderr[-3000:] + dry.stdout[-3000:]
    counts = job_counts(dry.stdout)
    assert counts["import_scan"] == 2 and counts["permeability"] == 1
    assert counts["permeability_with_flow"] == 1 and counts["render_flow"] == 1
    assert counts["rev_subvolume"] == 1 and counts["rev_permeability"] == 1  # 48 µm: the scan
    assert not {"pack", "voxelize", "plot_packing", "render_packing"} & set(counts)
    result = snakemake("--cores", "2", "--configfile", "study.yaml", cwd=tmp_path, timeout=600)
    assert result.returncode == 0, result.stderr[-5000:]
    results = tmp_path / "results" / "scan" / "scan"
    np.testing.assert_array_equal(read_image(results / "h2" / "image.h5").solid, solid)
    coarse = read_image(results / "h4" / "image.h5")
    assert coarse.labels.shape == (12, 12, 12) and coarse.voxel_size == 4.0
    rows = _summary_rows(tmp_path / "results" / "scan" / "summary.tsv")
    assert [float(r["voxel_size"]) for r in rows] == [4.0, 2.0]
    assert math.isclose(float(rows[1]["porosity"]), 1 - solid.mean(), abs_tol=1e-12)
    assert all(float(r["k_darcy_x"]) > 0 for r in rows)
    assert "packing_converged" not in rows[0]
    cube = json.loads((results / "h2" / "rev24" / "permeability_x.json").read_text())
    assert math.isclose(cube["porosity"], 1 - solid[:12, :12, :12].mean(), abs_tol=1e-12)
    headline = (tmp_path / "results" / "scan" / "headline.html").read_text()
    assert "k is computed in the whole image" in headline and "against the cube edge (24 µm" in headline
