"""``target_solid_fraction: max``: the densest converged packing, and diagnoses."""
import numpy as np
import pytest

import packing
from packing import engine
from pipeline_common import ConfigError

from . import naive

pytestmark = pytest.mark.usefixtures("one_numba_thread")


def dense(target, **compaction):
    """150 spheres (r uniform on [1, 1.4] µm) compacted by radius growth."""
    return {"box": [16, 16, 16], "seed": 3,
            "types": {"s": {"count": 150, "radius": {"law": "uniform", "min": 1.0, "max": 1.4},
                            "sigma_max": 0.05}},
            "engine": {"stagnation_window": 600, "max_steps": 20000},
            "protocol": [{"name": "dense", "compaction": {
                "target_solid_fraction": target, "rate": 1e-3, **compaction}}]}


@pytest.fixture(scope="module")
def densest():
    return packing.run(dense("max", increment=0.05, refinements=2))


def brute_force_converged(p):
    return naive.converged(p.center, p.radius, p.type, p.sigma_max, np.array([True]), p.box,
                           p.periodic)


def test_max_compaction_returns_a_converged_packing_denser_than_a_fixed_target(densest):
    p = densest
    stage = p.config["run"]["stages"][0]
    assert stage["termination"] == "densest" and p.converged
    assert brute_force_converged(p).all()
    phi = engine.solid_fraction(p.radius, p.box)
    assert stage["densest"]["solid_fraction"] == pytest.approx(phi)
    assert stage["compaction_reached"] == pytest.approx(phi)
    assert p.config["run"]["solid_fraction"] == pytest.approx(phi)
    assert phi > 0.6  # well above the loose start (0.13)
    # it gave up at a target it could not reach, having halved the increment twice
    failed = stage["densest"]["failed"]
    assert failed["target_solid_fraction"] == pytest.approx(phi * 1.0125)
    assert failed["types"]["s"]["overlapping"] > 0
    # a fixed target just below converges, and is less dense
    fixed = packing.run(dense(0.97 * phi))
    assert fixed.converged and brute_force_converged(fixed).all()
    assert engine.solid_fraction(fixed.radius, fixed.box) < phi


def test_unconverged_end_is_diagnosed_with_what_failed():
    cfg = dense(0.75)  # beyond what σ_max = 0.05 allows: ends by stagnation
    cfg["engine"]["stagnation_window"] = 300
    p = packing.run(cfg)
    run = p.config["run"]
    assert not p.converged and run["stages"][0]["termination"] == "stagnation"
    diagnosis = run["diagnosis"]
    assert diagnosis == run["stages"][0]["diagnosis"]
    over = naive.max_overlaps(p.center, p.radius, p.box, p.periodic) > 0.05
    assert diagnosis["types"]["s"]["overlapping"] == over.sum() > 0
    assert diagnosis["types"]["s"]["unconverged"] == (~brute_force_converged(p)).sum()
    assert "s " in diagnosis["text"] and "overlapping" in diagnosis["text"]
    # the best of the relaxation at the target, not of the compaction that led to it
    history = p.history["dense"]
    relaxed = np.isclose(history["solid_fraction"], 0.75)
    fractions = np.asarray(history["converged_fraction"])
    assert diagnosis["best_converged_fraction"] == pytest.approx(fractions[relaxed].max())
    assert fractions[relaxed].max() < fractions.max()


def test_diagnosis_text_and_details():
    counts = np.array([[120, 4000], [0, 12], [0, 9], [0, 2]])
    history = {"step": [0, 10, 20], "converged_fraction": [0.1, 0.998, 0.99]}
    text, details = engine.diagnosis(["grains", "fines"], counts, history, (0.61, 20))
    assert text == ("unconverged: fines 12 of 4000 (9 overlapping, 2 isolated, 1 without a "
                    "required partner); best converged fraction 0.9980 at step 10; densest "
                    "converged solid fraction 0.6100 at step 20")
    assert list(details["types"]) == ["fines"]
    assert details["types"]["fines"] == {"unconverged": 12, "of": 4000, "overlapping": 9,
                                         "isolated": 2, "other": 1}
    assert details["best_converged_step"] == 10 and details["densest_solid_fraction"] == 0.61
    # from the start of the last relaxation on only: the best of steps 20 and later
    _, since = engine.diagnosis(["grains", "fines"], counts, history, (0.61, 20), since=15)
    assert since["best_converged_fraction"] == 0.99 and since["best_converged_step"] == 20


def test_a_failed_relaxation_reports_its_own_best_converged_fraction(densest):
    # the stage converged before (fraction 1), the failed relaxation after it did not
    failed = densest.config["run"]["stages"][0]["densest"]["failed"]
    history = densest.history["dense"]
    assert max(history["converged_fraction"]) == 1.0
    assert failed["best_converged_fraction"] < 1.0
    assert failed["best_converged_step"] > failed["densest_step"]


@pytest.mark.parametrize("compaction, stage, key", [
    ({"target_solid_fraction": "maximum"}, {}, "compaction.target_solid_fraction"),
    ({"target_solid_fraction": 0.6, "increment": 0.1}, {}, "compaction.increment"),
    ({"target_solid_fraction": "max"}, {"until": "max_steps"},
     "compaction.target_solid_fraction"),
    ({"target_solid_fraction": "max"}, {"stagnation_window": 0},
     "compaction.target_solid_fraction"),
    ({"target_solid_fraction": "max", "refinements": -1}, {}, "compaction.refinements"),
])
def test_bad_max_compaction_is_refused(compaction, stage, key):
    cfg = dense(0.5)
    cfg["protocol"] = [{"name": "dense", "compaction": compaction, **stage}]
    with pytest.raises(ConfigError) as info:
        packing.PackingConfig.from_mapping(cfg)
    assert info.value.key == f"packing.protocol[0].{key}"


def test_cli_summary_line_gives_sizes_per_type_and_the_diagnosis(tmp_path):
    import subprocess
    import sys

    import yaml
    cfg = dense(0.75)
    cfg["engine"] = {"max_steps": 30, "radius_rate": 1e-3, "radius_bound": 0.05}
    cfg["accept_unconverged"] = True
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"packing": cfg}))
    proc = subprocess.run([sys.executable, "-m", "packing", str(tmp_path / "c.yaml"), "-o",
                           str(tmp_path / "p.h5")], capture_output=True, text=True, timeout=300)
    summary = proc.stderr.strip().splitlines()[-1]
    assert summary.startswith("wrote ") and "converged=False" in summary
    assert "s volume +0.00 % (radius change max 0.00 %, mean 0.00 %, KS " in summary
    run = packing.read(tmp_path / "p.h5").config["run"]
    assert run["diagnosis"]["text"] in summary and "WARNING: not converged, accepted" in summary
    assert "unconverged: s " in summary
