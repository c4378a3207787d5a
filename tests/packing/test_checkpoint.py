"""Checkpoints and resume: a resumed run is bit-identical to the uninterrupted one."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

import packing
from packing import checkpoint
from pipeline_common import InputFileError

EXAMPLES = Path(__file__).parents[2] / "config" / "examples"


def small_clogging():
    """Two stages with an insert, small enough to resume many times."""
    cfg = yaml.safe_load((EXAMPLES / "clogging.yaml").read_text())["packing"]
    cfg["types"]["fines"]["count"] = 300
    cfg["checkpoint_every"] = 150
    return cfg


pytestmark = pytest.mark.usefixtures("one_numba_thread")


def settle_then_squeeze():
    """Settling under gravity on a wall axis, then box compaction along x and z."""
    return {"box": [14, 14, 18], "walls": ["z"], "seed": 9, "checkpoint_every": 40,
            "types": {"s": {"count": 80, "radius": {"law": "uniform", "min": 1.0, "max": 1.3}}},
            "engine": {"random_force": 0.0},
            "protocol": [{"name": "fall", "gravity": [0, 0, -0.05], "window_push": 0.0,
                          "until": "settled", "settle_speed": 0.2, "max_steps": 400},
                         {"name": "squeeze", "until": "max_steps", "max_steps": 300,
                          "compaction": {"mode": "box", "target_solid_fraction": 0.5,
                                         "rate": 1e-3, "axes": ["x", "z"]}}]}


@pytest.fixture(scope="module")
def every_checkpoint(tmp_path_factory):
    """The uninterrupted run's file, and a copy of every checkpoint it wrote, with
    (stage index, in-stage step or None at a stage end)."""
    folder = tmp_path_factory.mktemp("checkpoints")
    copies = []
    original = checkpoint.write_checkpoint

    def spy(so_far, arrays, meta, path):
        original(so_far, arrays, meta, path)
        copy = folder / f"ck{len(copies)}.h5"
        shutil.copy(path, copy)
        copies.append((copy, meta["stage_index"], (meta["runner"] or {}).get("step")))

    checkpoint.write_checkpoint = spy
    try:
        result = packing.run(small_clogging(), checkpoint=folder / "ck.h5")
    finally:
        checkpoint.write_checkpoint = original
    packing.write(result, folder / "full.h5")
    return folder / "full.h5", copies


def test_checkpoints_at_stage_ends_and_every_n_steps(every_checkpoint):
    full, copies = every_checkpoint
    kinds = [(stage, step) for _, stage, step in copies]
    assert (1, None) in kinds and kinds[-1] == (2, None)  # after stage 0 and at the end
    assert (0, 150) in kinds and any(stage == 1 and step for stage, step in kinds)
    for path, _stage, step in copies:
        with h5py.File(path) as f:  # every checkpoint step is a multiple of checkpoint_every
            meta = json.loads(f["checkpoint"].attrs["meta"])
        if step is not None:
            assert (meta["steps"] + step) % 150 == 0


@pytest.mark.parametrize("which", ["first mid-stage", "stage boundary", "second stage",
                                   "last"])
def test_resume_gives_a_bit_identical_file(every_checkpoint, tmp_path, which):
    full, copies = every_checkpoint
    pick = {"first mid-stage": next(c for c in copies if c[1] == 0),
            "stage boundary": next(c for c in copies if c[1:] == (1, None)),
            "second stage": next(c for c in copies if c[1] == 1 and c[2]),
            "last": copies[-1]}[which]
    resumed = packing.run(small_clogging(), resume=pick[0])
    packing.write(resumed, tmp_path / "resumed.h5")
    expected = packing.read(full)
    np.testing.assert_array_equal(resumed.center, expected.center)
    np.testing.assert_array_equal(resumed.radius, expected.radius)
    for stage, quantities in expected.history.items():
        for name, values in quantities.items():
            np.testing.assert_array_equal(resumed.history[stage][name], values)
    assert (tmp_path / "resumed.h5").read_bytes() == full.read_bytes()


def test_checkpoint_is_a_packing_of_the_spheres_present(every_checkpoint):
    _, copies = every_checkpoint
    first = packing.read(copies[0][0])  # mid framework: the fines are not inserted yet
    assert first.n == 60 and set(first.type) == {0} and first.steps == 150
    boundary = packing.read(next(c for c in copies if c[1:] == (1, None))[0])
    assert list(boundary.history) == ["framework"]


def test_checkpoint_frequency_is_not_part_of_the_fingerprint(every_checkpoint, tmp_path):
    full, copies = every_checkpoint
    cfg = dict(small_clogging(), checkpoint_every=0)
    resumed = packing.run(cfg, resume=copies[0][0])
    np.testing.assert_array_equal(resumed.center, packing.read(full).center)


def test_resume_refuses_missing_foreign_and_other_config_files(every_checkpoint, tmp_path):
    full, copies = every_checkpoint
    with pytest.raises(InputFileError, match=r"nothing\.h5: cannot be opened"):
        packing.run(small_clogging(), resume=tmp_path / "nothing.h5")
    with pytest.raises(InputFileError, match=r"full\.h5: is a packing but not a checkpoint"):
        packing.run(small_clogging(), resume=full)
    with pytest.raises(InputFileError, match=r"ck0\.h5: checkpoint of a different config"):
        packing.run(dict(small_clogging(), seed=4), resume=copies[0][0])


def test_resume_refuses_a_checkpoint_of_an_older_packer_naming_what_it_lacks(every_checkpoint,
                                                                            tmp_path):
    _, copies = every_checkpoint
    old = tmp_path / "old.h5"
    shutil.copy(copies[0][0], old)
    with h5py.File(old, "r+") as f:  # as the packer wrote it before it kept best_violation
        names = []
        f.visititems(lambda name, node: names.append(name)
                     if name.endswith("state/best_violation") else None)
        assert names
        for name in names:
            del f[name]
    with pytest.raises(InputFileError, match=r"old\.h5: written by an older version of the "
                                             r"packer: it lacks the per-sphere best_violation"):
        packing.run(small_clogging(), resume=old)


def test_resume_refuses_a_mid_stage_checkpoint_without_the_radius_aids_gate(
        every_checkpoint, tmp_path):
    _, copies = every_checkpoint
    mid_stage = next(path for path, _, step in copies if step is not None)
    old = tmp_path / "old.h5"
    shutil.copy(mid_stage, old)
    with h5py.File(old, "r+") as f:  # as the packer wrote it before the aid waited for a stall
        meta = json.loads(f["checkpoint"].attrs["meta"])
        for name in ("aid_best", "aid_best_step", "aid_steps"):
            del meta["runner"][name]
        f["checkpoint"].attrs["meta"] = json.dumps(meta)
    with pytest.raises(InputFileError, match=r"old\.h5: written in the middle of a stage by "
                                             r"an older version of the packer: it lacks the "
                                             r"stage's aid_best, aid_best_step, aid_steps"):
        packing.run(small_clogging(), resume=old)


def test_resume_during_gravity_and_box_compaction(tmp_path, monkeypatch):
    """Counters of the other stage kinds (box, affine shift, settle) survive a resume."""
    cfg = settle_then_squeeze()
    saved = []
    original = checkpoint.write_checkpoint

    def spy(so_far, arrays, meta, path):
        original(so_far, arrays, meta, path)
        if meta["runner"] and meta["stage_index"] == 1 and not meta["runner"]["compacted"]:
            saved.append(shutil.copy(path, tmp_path / f"ck{len(saved)}.h5"))

    monkeypatch.setattr(checkpoint, "write_checkpoint", spy)
    full = packing.run(cfg, checkpoint=tmp_path / "ck.h5")
    monkeypatch.setattr(checkpoint, "write_checkpoint", original)
    assert saved and full.box[2] < 18 and full.box[1] == 14  # caught mid-compaction
    packing.write(full, tmp_path / "full.h5")
    packing.write(packing.run(cfg, resume=saved[-1]), tmp_path / "resumed.h5")
    assert (tmp_path / "resumed.h5").read_bytes() == (tmp_path / "full.h5").read_bytes()


def wait_for_checkpoint(path, proc, timeout=120.0):
    """Poll until the checkpoint exists (the run is still going) or the process ends."""
    deadline = time.monotonic() + timeout
    while not path.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    return path.exists()


def test_sigkill_after_a_checkpoint_then_resume_is_bit_identical(tmp_path):
    cfg = yaml.safe_load((EXAMPLES / "sedimentation.yaml").read_text())
    cfg["packing"]["checkpoint_every"] = 200
    for stage, steps in zip(cfg["packing"]["protocol"], (800, 1500, 2000)):
        stage["max_steps"] = steps  # shorter, still three stages
    cfg["packing"]["accept_unconverged"] = True  # shortened: it need not converge
    (tmp_path / "sed.yaml").write_text(yaml.safe_dump(cfg))
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    # the uninterrupted run, here on one thread like the subprocesses (this also warms the
    # numba cache for them)
    packing.write(packing.run(tmp_path / "sed.yaml"), tmp_path / "full.h5")

    def cli(*args):
        return [sys.executable, "-m", "packing", str(tmp_path / "sed.yaml"), *map(str, args)]

    checkpoint = tmp_path / "ck.h5"
    proc = subprocess.Popen(cli("-o", tmp_path / "killed.h5", "--checkpoint", checkpoint),
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait_for_checkpoint(checkpoint, proc)
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL  # killed, not finished
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (tmp_path / "killed.h5").exists()
    assert packing.read(checkpoint).steps < packing.read(tmp_path / "full.h5").steps
    done = subprocess.run(cli("-o", tmp_path / "resumed.h5", "--checkpoint", checkpoint,
                              "--resume", checkpoint), env=env, timeout=300,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "resumed.h5").read_bytes() == (tmp_path / "full.h5").read_bytes()


def test_cli_resume_errors_exit_2_naming_the_file(tmp_path):
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({"packing": small_clogging()}))
    proc = subprocess.run([sys.executable, "-m", "packing", str(tmp_path / "c.yaml"), "-o",
                           str(tmp_path / "o.h5"), "--resume", str(tmp_path / "gone.h5")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "gone.h5: cannot be opened" in proc.stderr


def test_resume_during_a_max_compaction_with_radius_changes(tmp_path, monkeypatch):
    """The densest state so far and the radius aid's per-sphere state survive a resume."""
    cfg = {"box": [14, 14, 14], "seed": 2, "checkpoint_every": 100,
           "types": {"s": {"count": 100, "radius": {"law": "uniform", "min": 1.0, "max": 1.4},
                           "sigma_max": 0.05}},
           "engine": {"stagnation_window": 400, "max_steps": 6000, "radius_rate": 1e-3,
                      "radius_bound": 0.05, "radius_patience": 50},
           "protocol": [{"name": "dense", "compaction": {
               "target_solid_fraction": "max", "rate": 2e-3, "increment": 0.08,
               "refinements": 1}}]}
    saved = []
    original = checkpoint.write_checkpoint

    def spy(so_far, arrays, meta, path):
        original(so_far, arrays, meta, path)
        runner = meta["runner"]
        if runner and runner["densest_fraction"] is not None and not runner["compacted"]:
            saved.append(shutil.copy(path, tmp_path / f"ck{len(saved)}.h5"))

    monkeypatch.setattr(checkpoint, "write_checkpoint", spy)
    full = packing.run(cfg, checkpoint=tmp_path / "ck.h5")
    monkeypatch.setattr(checkpoint, "write_checkpoint", original)
    assert saved and full.config["run"]["stages"][0]["termination"] == "densest"
    packing.write(full, tmp_path / "full.h5")
    packing.write(packing.run(cfg, resume=saved[-1]), tmp_path / "resumed.h5")
    assert (tmp_path / "resumed.h5").read_bytes() == (tmp_path / "full.h5").read_bytes()
