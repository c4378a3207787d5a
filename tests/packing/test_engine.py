"""Real small runs: the output re-checked by brute force, reproducibility, CLI, errors."""
import io
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

import packing
from pipeline_common import ConfigError

from . import naive

SMALL = {"box": [24, 24, 24], "seed": 7,
         "types": {"big": {"count": 12, "radius": {"law": "uniform", "min": 3.0, "max": 4.0},
                           "sigma_max": 0.05},
                   "small": {"count": 150, "radius": {"law": "power", "exponent": -3,
                                                      "min": 0.6, "max": 1.2},
                             "sigma_max": 0.02}},
         "engine": {"max_steps": 20000, "radius_rate": 1e-4, "radius_bound": 0.05}}


@pytest.fixture(scope="module")
def small_run():
    return packing.run(SMALL)


def test_small_multiscale_run_converges_and_brute_force_agrees(small_run):
    p = small_run
    assert p.converged and p.config["run"]["stages"][0]["termination"] == "converged"
    smax = p.sigma_max
    ok = naive.converged(p.center, p.radius, p.type, smax, np.array([True, True]), p.box,
                         p.periodic)
    assert ok.all()
    assert p.config["run"]["max_overlap"] == pytest.approx(
        naive.max_overlaps(p.center, p.radius, p.box, p.periodic).max())
    assert np.all(np.diff(p.type) >= 0)  # spheres come back in their original order
    hist = p.history["main"]
    assert hist["converged_fraction"][-1] == 1.0 and hist["step"][-1] == p.steps
    report = p.config["run"]["size_report"]
    assert max(v["max_relative_change"] for v in report.values()) <= 0.05 + 1e-12


def test_an_observer_sees_every_step_and_changes_nothing(small_run):
    seen = []
    watched = packing.run(SMALL, observe=lambda stage: seen.append(
        (stage.step, stage.state.x.shape[0], stage.rebuilds)))
    assert [s[0] for s in seen] == list(range(1, small_run.steps + 1))
    assert {s[1] for s in seen} == {162} and seen[-1][2] >= 1
    np.testing.assert_array_equal(watched.center, small_run.center)
    np.testing.assert_array_equal(watched.radius, small_run.radius)


def test_same_seed_gives_identical_file(tmp_path):
    short = dict(SMALL, engine=dict(SMALL["engine"], max_steps=400, until="max_steps"))
    first = packing.run(short)
    packing.write(first, tmp_path / "a.h5")
    packing.write(packing.run(short), tmp_path / "b.h5")
    assert (tmp_path / "a.h5").read_bytes() == (tmp_path / "b.h5").read_bytes()
    back = packing.read(tmp_path / "a.h5")
    np.testing.assert_array_equal(back.center, first.center)
    assert back.config == first.config
    other = packing.run(dict(short, seed=8))
    assert not np.array_equal(other.center, first.center)


def test_protocol_stages_run_in_order_with_their_overrides():
    cfg = dict(SMALL, protocol=[{"name": "loose", "max_steps": 40, "until": "max_steps",
                                 "sigma_max": {"small": 0.3}},
                                {"name": "tight", "max_steps": 30, "until": "max_steps"}])
    p = packing.run(cfg)
    assert list(p.history) == ["loose", "tight"] and p.steps == 70
    assert p.history["tight"]["step"][0] == 40 and p.history["tight"]["step"][-1] == 70
    assert list(p.sigma_max) == [0.05, 0.02]
    assert [s["steps"] for s in p.config["run"]["stages"]] == [40, 30]


def test_walls_keep_spheres_inside():
    cfg = {"box": [12, 12, 12], "walls": [False, False, True], "seed": 2,
           "types": {"s": {"count": 60, "radius": 1.0, "sigma_max": 0.05}},
           "engine": {"max_steps": 3000}}
    p = packing.run(cfg)
    z = p.center[:, 2]
    assert np.all(z - p.radius >= -0.05 * 2 * p.radius - 1e-9)
    assert np.all(z + p.radius <= 12 + 0.05 * 2 * p.radius + 1e-9)
    assert p.converged


def test_run_refuses_a_small_box():
    tiny = dict(SMALL, box=[10, 24, 24])
    with pytest.raises(ConfigError, match=r"packing.box\[0\].*twice the largest"):
        packing.run(tiny)


def test_cli_writes_packing_and_log(tmp_path):
    import yaml
    cfg = dict(SMALL, engine={"max_steps": 50}, accept_unconverged=True)  # 50 steps only
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"packing": cfg}, sort_keys=False))
    out = tmp_path / "p.h5"
    proc = subprocess.run([sys.executable, "-m", "packing", str(tmp_path / "c.yaml"), "-o",
                           str(out), "--log", str(tmp_path / "log.txt")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "converged=" in proc.stderr and "max_overlap=" in proc.stderr
    assert packing.read(out).steps == 50
    assert "stage main ended after 50 steps" in (tmp_path / "log.txt").read_text()
    (tmp_path / "bad.yaml").write_text("packing: {box: [1, 2, 3], types: {}}")
    proc = subprocess.run([sys.executable, "-m", "packing", str(tmp_path / "bad.yaml"), "-o",
                           str(out)], capture_output=True, text=True)
    assert proc.returncode == 2 and "packing.types" in proc.stderr


@pytest.mark.slow
def test_default_example_converges():
    from pathlib import Path
    p = packing.run(Path(__file__).parents[2] / "config/examples/default_packing.yaml")
    assert p.converged


def test_search_directions_are_keyed_by_seed_id_and_step(rng):
    from packing._kernels_stage import search_directions
    ids = rng.integers(0, 10 ** 9, 40)
    out = np.empty((ids.size, 3))
    search_directions(ids, 7, 123, out)
    expected = np.array([naive.naive_direction(7, int(i), 123) for i in ids])
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-14)
    subset = np.empty((5, 3))  # who else draws does not matter
    search_directions(ids[[9, 3, 30, 0, 17]], 7, 123, subset)
    np.testing.assert_array_equal(subset, out[[9, 3, 30, 0, 17]])
    other = np.empty_like(out)
    search_directions(ids, 7, 124, other)
    assert np.all(np.abs(np.sum(other * out, axis=1)) < 1)
    many = np.empty((20000, 3))
    search_directions(np.arange(20000), 1, 5, many)
    for axis in range(3):  # isotropic: each component uniform on [−1, 1]
        assert stats.kstest(many[:, axis], "uniform", args=(-1, 2)).pvalue > 1e-3


def test_cli_keeps_ranks_times_threads_within_the_cores():
    from packing.cli import threads_per_rank
    assert threads_per_rank(8, 8, 1) == 8      # one process: as requested
    assert threads_per_rank(8, 8, 2) == 4      # two ranks on the node share its cores
    assert threads_per_rank(2, 16, 2) == 2     # never more than NUMBA_NUM_THREADS
    assert threads_per_rank(4, 2, 3) == 1      # more ranks than cores: one thread each


def test_progress_has_an_eta_only_for_a_fixed_step_count():
    """A stage that runs ``max_steps`` steps knows its remaining work (step/limit and an
    ETA); a converging stage does not, so it shows its step, rate and step limit only."""
    stream = io.StringIO()
    cfg = {"box": [12, 12, 12], "seed": 2,
           "types": {"g": {"count": 40, "radius": {"law": "uniform", "min": 1.0, "max": 1.2}}},
           "protocol": [{"name": "fixed", "until": "max_steps", "max_steps": 30},
                        {"name": "pack", "until": "converged", "max_steps": 20000}]}
    packing.run(cfg, progress_stream=stream, log_interval=0.0)
    lines = stream.getvalue().splitlines()
    fixed = [line for line in lines if line.startswith("packing[fixed]: ")]
    pack = [line for line in lines if line.startswith("packing[pack]: ")]
    assert fixed and pack
    assert all("/30, " in line and "step_limit" not in line for line in fixed)
    assert all(", ETA " in line for line in fixed[1:])  # the first line has no rate yet
    assert all(", ETA " not in line and "/20000" not in line and "step_limit=20000" in line
               for line in pack)
