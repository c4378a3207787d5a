"""Resumable analysis (analysis/checkpoint.py): a killed run keeps its finished measures, a
rerun reuses them (only with the same image, config and code) and gives the outputs of an
uninterrupted run; nothing is left after success. Blockwise, a measure killed halfway goes
on after the blocks it had saved (analysis/blockresume.py)."""
import dataclasses
import io
import json
import os
import signal
import time

import h5py
import numpy as np
import pytest
from scipy import ndimage

from analysis import checkpoint as ckpt
from analysis.config import MEASURES, AnalysisConfig
from analysis.core import analyse
from analysis.io import read_analysis
from pipeline_common import code_version, provenance
from tests.conftest import assert_same_tree
from voxelize.io import read_image, write_image

from .conftest import kill, run_cli, start, wait_for


def _image(path, n, seed=4):
    """A random porous image with grains of a few voxels (so every measure has work)."""
    noise = np.random.default_rng(seed).random((n, n, n))
    solid = ndimage.uniform_filter(noise, 3, mode="wrap") > 0.52
    write_image(path, solid.astype(np.uint8), voxel_size=1.5, periodic=(True,) * 3, type_names=["g"])
    image = read_image(path)
    image.attrs["image_sha256"] = f"sha-of-{path.name}"
    return image


def _assert_same(a, b, skip=()):
    """Every field of two AnalysisResults equal (arrays bit for bit), timings aside."""
    for f in dataclasses.fields(a):
        if f.name not in ("seconds", *skip):
            assert_same_tree(getattr(a, f.name), getattr(b, f.name), f.name)


def _assert_outputs_equal(reference, out):
    """``out``'s analysis.json (but its timings) and analysis.h5 equal the uninterrupted
    run's ref.json and ref.h5 in ``reference``."""
    ref, got = (json.loads(p.read_text()) for p in (reference / "ref.json", out / "analysis.json"))
    assert {k: v for k, v in ref.items() if not k.startswith("seconds_")} == \
           {k: v for k, v in got.items() if not k.startswith("seconds_")}
    a, b = read_analysis(reference / "ref.h5"), read_analysis(out / "analysis.h5")
    assert sorted(a) == sorted(b)
    for name in a:
        if isinstance(a[name], np.ndarray):
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    folder = tmp_path_factory.mktemp("analysis_resume")
    image = _image(folder / "image.h5", 24)
    config = AnalysisConfig(s2_r_max=9.0)
    return image, config, analyse(image, config, progress=None)


def test_resumable_equals_analyse_and_reuses_every_saved_measure(small, tmp_path, monkeypatch):
    image, config, reference = small
    output = tmp_path / "analysis.h5"
    first = ckpt.analyse_resumable(image, config, output, progress=None)
    _assert_same(first, reference)
    folder = ckpt.partial_folder(output)
    assert folder == tmp_path / ".analysis.h5.partial"
    assert sorted(p.name for p in folder.iterdir()) == sorted(f"{m}.h5" for m in MEASURES)

    def no_work(*args, **kwargs):
        raise AssertionError("a saved measure was computed again")

    monkeypatch.setattr(ckpt, "analyse", no_work)
    again = ckpt.analyse_resumable(image, config, output, progress=None)
    _assert_same(again, reference)
    assert again.seconds == first.seconds  # the timings of the run that computed them
    ckpt.discard_partial(output)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("change", ["config", "image", "truncated", "fresh"])
def test_saved_measures_of_another_run_are_computed_again(small, tmp_path, monkeypatch, change):
    image, config, reference = small
    output = tmp_path / "analysis.h5"
    ckpt.analyse_resumable(image, dataclasses.replace(config, measures=("porosity", "psd")), output,
                           progress=None)
    folder = ckpt.partial_folder(output)
    kwargs = {}
    if change == "config":
        ckpt.analyse_resumable(image, dataclasses.replace(config, measures=("porosity", "psd"), psd_bins=7),
                               output, progress=None)  # overwrites both with the new key
    elif change == "image":
        image = dataclasses.replace(image, attrs={**image.attrs, "image_sha256": "another image"})
    elif change == "truncated":
        (folder / "psd.h5").write_bytes((folder / "psd.h5").read_bytes()[:500])
    else:
        kwargs["fresh"] = True
    computed = []
    real = ckpt.analyse
    monkeypatch.setattr(ckpt, "analyse", lambda im, cfg, **kw: computed.append(cfg.measures) or real(im, cfg, **kw))
    result = ckpt.analyse_resumable(image, config, output, progress=None, **kwargs)
    _assert_same(result, reference, skip=("image_attrs",) if change == "image" else ())
    expected = {"truncated": [m for m in MEASURES if m != "porosity"]}.get(change, list(MEASURES))
    assert [m for (m,) in computed] == expected


@pytest.mark.parametrize("change", [
    {"commit": "0" * 40, "dirty": False, "changes_sha256": None},  # another commit
    {"dirty": True, "changes_sha256": "1" * 64},  # the same commit with other uncommitted changes
    {"version": "0.0.1"},  # another installed version
])
def test_saved_measures_of_other_code_are_named_and_computed_again(small, tmp_path, monkeypatch,
                                                                    change):
    image, config, reference = small
    config = dataclasses.replace(config, measures=("porosity", "psd"))
    output = tmp_path / "analysis.h5"
    other = dataclasses.replace(code_version(), **change)
    with monkeypatch.context() as patch:  # the earlier run: the same image and config, other code
        patch.setattr(provenance, "code_version", lambda: other)
        patch.setattr(ckpt, "code_version", lambda: other)
        ckpt.analyse_resumable(image, config, output, progress=None)
    computed = []
    real = ckpt.analyse
    monkeypatch.setattr(ckpt, "analyse", lambda im, cfg, **kw: computed.append(cfg.measures) or real(im, cfg, **kw))
    stream = io.StringIO()
    result = ckpt.analyse_resumable(image, config, output, progress=stream)
    for name in config.measures:
        assert_same_tree(getattr(result, name), getattr(reference, name), name)
    assert computed == [("porosity",), ("psd",)]
    notices = [line for line in stream.getvalue().splitlines() if "other code" in line]
    assert notices == [(f"analysis: the saved partial results of porosity, psd were made by "
                        f"other code ({other.describe()}; this run: {code_version().describe()}): "
                        "computing them again")]
    computed.clear()
    stream = io.StringIO()
    ckpt.analyse_resumable(image, config, output, progress=stream)  # now saved by this code
    assert computed == [] and "other code" not in stream.getvalue()


def test_saved_measures_without_a_code_record_are_named_unrecorded(small, tmp_path):
    image, config, _ = small
    config = dataclasses.replace(config, measures=("porosity",))
    output = tmp_path / "analysis.h5"
    ckpt.analyse_resumable(image, config, output, progress=None)
    with h5py.File(ckpt.partial_folder(output) / "porosity.h5", "r+") as f:
        del f.attrs["code"]  # as written before the code was recorded, with another key
        f.attrs["key"] = "0" * 64
    stream = io.StringIO()
    ckpt.analyse_resumable(image, config, output, progress=stream)
    assert ("analysis: the saved partial results of porosity were made by other code "
            "(unrecorded; this run: ") in stream.getvalue()


def test_partial_files_hold_only_analysis_classes(small, tmp_path):
    image, config, _ = small
    output = tmp_path / "analysis.h5"
    ckpt.analyse_resumable(image, dataclasses.replace(config, measures=("porosity",)), output, progress=None)
    path = ckpt.partial_folder(output) / "porosity.h5"
    with h5py.File(path, "r+") as f:
        f["result"].attrs["__class__"] = "subprocess:Popen"
    key = ckpt.run_key(image.attrs["image_sha256"], dataclasses.replace(config, measures=("porosity",)))
    assert ckpt.load_measure(ckpt.partial_folder(output), key, "porosity", config) is None


def test_analysis_killed_then_rerun_reuses_finished_measures_and_equals_uninterrupted(tmp_path):
    _image(tmp_path / "image.h5", 64)
    args = ["-m", "analysis", tmp_path / "image.h5"]
    straight = run_cli(*args, "-o", tmp_path / "ref.h5", "--json", tmp_path / "ref.json", timeout=300)
    assert straight.returncode == 0, straight.stderr

    out = tmp_path / "killed"
    out.mkdir()
    job = [*args, "-o", out / "analysis.h5", "--json", out / "analysis.json"]
    # compiled, this image's measures take milliseconds: the killed run compiles its kernels
    # afresh (an empty numba cache), so the kill lands while a measure still runs
    proc = start(*job, stdout=None, stderr=None, extra_env={"NUMBA_CACHE_DIR": str(tmp_path / "cold")})
    partial = ckpt.partial_folder(out / "analysis.h5")
    t0 = time.monotonic()
    while not (partial / "connectivity.h5").exists():
        assert proc.poll() is None, "analysis ended before its second measure was saved"
        assert time.monotonic() - t0 < 300
        time.sleep(0.02)
    time.sleep(np.random.default_rng(3).uniform(0.0, 0.3))
    kill(proc)
    saved = sorted(p.stem for p in partial.glob("*.h5"))
    assert {"porosity", "connectivity"} <= set(saved)
    assert sorted(p.name for p in out.iterdir()) == [partial.name]  # no output that looks finished

    rerun = run_cli(*job, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    for measure in saved:
        assert f"measure={measure}, reused=1" in rerun.stderr
    assert sorted(p.name for p in out.iterdir()) == ["analysis.h5", "analysis.json"]
    _assert_outputs_equal(tmp_path, out)


@pytest.mark.parametrize("signum", [signal.SIGKILL,
                                    pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_blockwise_measure_killed_halfway_resumes_after_its_saved_blocks(tmp_path, signum):
    _image(tmp_path / "image.h5", 40)
    study = tmp_path / "study.yaml"
    study.write_text("analysis: {blockwise: true, block: 8, checkpoint_seconds: 0, psd_bins: 20,\n"
                     "           measures: [porosity, psd]}\n")
    args = ["-m", "analysis", tmp_path / "image.h5", "--config", study]
    straight = run_cli(*args, "-o", tmp_path / "ref.h5", "--json", tmp_path / "ref.json", timeout=300)
    assert straight.returncode == 0, straight.stderr

    out = tmp_path / "killed"
    out.mkdir()
    job = [*args, "-o", out / "analysis.h5", "--json", out / "analysis.json"]
    proc = start(*job)
    checkpoint = ckpt.partial_folder(out / "analysis.h5") / "psd.blocks.h5"
    wait_for(checkpoint, proc, timeout=300)  # after the first of 125 blocks, each then saved
    time.sleep(np.random.default_rng(signum).uniform(0.0, 0.2))
    if signum == signal.SIGKILL:
        kill(proc)
    else:  # the block that runs is finished and saved, then the run ends
        os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 143, err
        assert "analysis: interrupted by SIGTERM" in err.decode()
    assert checkpoint.exists() and not (checkpoint.parent / "psd.h5").exists()
    with h5py.File(checkpoint) as f:
        done, blocks = int(f["passes/0"].attrs["done"]), int(f["passes/0"].attrs["blocks"])
    assert 0 < done < blocks == 125

    rerun = run_cli(*job, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert "measure=porosity, block=8, reused=1" in rerun.stderr
    assert f"analysis: psd: resuming its distance pass after {done} of 125 blocks" in rerun.stderr
    assert f"measure=psd, block=8, reused=0, resumed_blocks={done}," in rerun.stderr
    _assert_outputs_equal(tmp_path, out)
    assert sorted(p.name for p in out.iterdir()) == ["analysis.h5", "analysis.json"]
