"""SIGKILL at a random moment: no partial output that looks finished; a rerun gives the
uninterrupted result (LBM: resumed from its checkpoint, k identical bit for bit)."""
import json
import time

import h5py
import numpy as np
import pytest

from pipeline_common.atomic import temporary_owner

from .conftest import LBM_STUDY, kill, run_cli, start, wait_for, write_lbm_image, write_packing


def _leftovers(folder, finished):
    """Files in ``folder`` other than ``finished`` must be hidden temporary names only."""
    names = sorted(p.name for p in folder.iterdir())
    assert finished not in names
    for name in names:
        assert name.startswith(".") and ".tmp-" in name, names
    return names


def _lbm(tmp_path, max_steps, seed, n=16):
    image = write_lbm_image(tmp_path / "image.h5", n)
    study = tmp_path / "study.yaml"
    study.write_text(LBM_STUDY % max_steps)
    ref = tmp_path / "ref"
    ref.mkdir()
    straight = run_cli("-m", "lbm", image, "--axis", "x", "--config", study, "-o", ref / "p.json")
    assert straight.returncode == 0, straight.stderr
    k_straight = json.loads((ref / "p.json").read_text())

    out = tmp_path / "killed"
    out.mkdir()
    ckpt = tmp_path / "ckpt.h5"
    args = ["-m", "lbm", image, "--axis", "x", "--config", study, "-o", out / "p.json", "--checkpoint", ckpt]
    proc = start(*args)
    wait_for(ckpt, proc)
    time.sleep(np.random.default_rng(seed).uniform(0.0, 0.3))
    if proc.poll() is not None:
        pytest.skip("the run finished before the kill (machine too fast for this size)")
    kill(proc)
    if (out / "p.json").exists():  # killed after its atomic rename, while exiting
        finished = json.loads((out / "p.json").read_text())
        assert finished["k_lattice"] == k_straight["k_lattice"]
        pytest.skip("the run wrote its result before the kill (machine too fast for this size)")
    _leftovers(out, "p.json")
    with h5py.File(ckpt, "r"):  # the checkpoint on disk is complete (written atomically)
        pass
    resumed = run_cli(*args, "--resume", ckpt)
    assert resumed.returncode == 0, resumed.stderr
    k_resumed = json.loads((out / "p.json").read_text())
    assert k_resumed["steps"] == k_straight["steps"] > 100
    assert k_resumed["k_lattice"] == k_straight["k_lattice"]
    assert k_resumed["superficial_velocity"] == k_straight["superficial_velocity"]


def test_lbm_killed_then_resumed_gives_identical_k(tmp_path):
    _lbm(tmp_path, 2000, seed=1)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3, 4])
def test_lbm_killed_at_other_moments(tmp_path, seed):
    _lbm(tmp_path, 4000, seed=seed, n=20)


def _voxelize(tmp_path, seed, h):
    rng = np.random.default_rng(5)
    box = 60.0
    packing = write_packing(tmp_path / "packing.h5", center=rng.uniform(0, box, (300, 3)),
                            radius=rng.uniform(1.0, 5.0, 300), box=(box,) * 3)
    ref = tmp_path / "ref"
    ref.mkdir()
    straight = run_cli("-m", "voxelize", packing, "--voxel-size", h, "-o", ref / "image.h5", "--quiet")
    assert straight.returncode == 0, straight.stderr

    out = tmp_path / "killed"
    out.mkdir()
    args = ["-m", "voxelize", packing, "--voxel-size", h, "-o", out / "image.h5", "--quiet"]
    proc = start(*args)
    # wait until the temporary file exists (the writer has started), then a random moment
    t0 = time.monotonic()
    while not any(out.iterdir()):
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        assert time.monotonic() - t0 < 120
        time.sleep(0.01)
    # a quiet machine writes this image in about 0.3 s: kill within the first 0.1 s of it
    time.sleep(np.random.default_rng(seed).uniform(0.0, 0.1))
    if proc.poll() is not None:
        pytest.skip("voxelize finished before the kill (machine too fast for this size)")
    kill(proc)
    if (out / "image.h5").exists():
        pytest.skip("the kill landed after the atomic rename (voxelize was writing the .xdmf)")
    left = _leftovers(out, "image.h5")
    assert left, "the temporary file should still be there (it was seen before the kill)"
    for name in left:  # each temporary names the killed writer's host and pid
        assert temporary_owner(out / name, out / "image.h5")[1] == proc.pid
    rerun = run_cli(*args)
    assert rerun.returncode == 0, rerun.stderr
    assert not [p.name for p in out.iterdir() if ".tmp-" in p.name]  # the rerun removed them
    assert f"removed {out / left[0]}: temporary file of a killed earlier write" in rerun.stderr
    with h5py.File(ref / "image.h5", "r") as a, h5py.File(out / "image.h5", "r") as b:
        np.testing.assert_array_equal(a["image"][()], b["image"][()])
        for key in ("solid_fraction_voxels", "solid_fraction_continuum", "voxel_size", "source"):
            assert a.attrs[key] == b.attrs[key], key


def test_voxelize_killed_leaves_only_a_temporary_name_and_rerun_is_equal(tmp_path):
    _voxelize(tmp_path, seed=1, h=0.12)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 3])
def test_voxelize_killed_at_other_moments(tmp_path, seed):
    _voxelize(tmp_path, seed=seed, h=0.08)
