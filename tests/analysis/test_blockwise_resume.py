"""A blockwise measure killed halfway resumes after the blocks it had checkpointed
(analysis/blockresume.py): the rerun reads exactly the blocks after the checkpoint and gives
the uninterrupted result bit for bit; a checkpoint of another image, config or block plan,
or a damaged one, is said and ignored."""
import dataclasses
import io
import os
import signal
import types

import h5py
import numpy as np
import pytest

from analysis import AnalysisConfig, blockresume
from analysis import blockwise as bw
from analysis.blockresume import MeasureCheckpoint, blocks_path
from analysis.blocks import ArraySource
from analysis.checkpoint import partial_folder, run_key
from pipeline_common import ConfigError, contract
from tests.conftest import assert_same_tree

from .test_blockwise import IMAGES

H = 0.5
BLOCK = 6                                   # 4 x 4 x 3 = 48 blocks of the 23 x 19 x 17 image


class Killed(BaseException):
    """Stands for SIGKILL: nothing of the run's own handles it."""


class Recording(ArraySource):
    """An image read box by box that records every box read (block, halos) and can stop
    the run at the read ``kill_at``, or send itself ``signum`` there."""

    def __init__(self, labels, sha="image-a", kill_at=None, signum=None, clock=None):
        super().__init__(labels, voxel_size=H, periodic=(True, False, True),
                         type_names=("grains", "fines"))
        self.attrs = {"image_sha256": sha}
        self.reads, self.kill_at, self.signum, self.clock = [], kill_at, signum, clock

    def read_box(self, lo, hi, periodic, halo_lo=0, halo_hi=0):
        if len(self.reads) == self.kill_at:
            if self.signum is None:
                raise Killed
            os.kill(os.getpid(), self.signum)
        if self.clock is not None:
            self.clock.now += 1.0           # every box read takes one second
        self.reads.append((tuple(lo), tuple(hi), tuple(np.broadcast_to(halo_lo, (3,)).tolist()),
                           tuple(np.broadcast_to(halo_hi, (3,)).tolist())))
        return super().read_box(lo, hi, periodic, halo_lo, halo_hi)


def _config(measure, **changes):
    settings = dict(blockwise=True, block=BLOCK, s2_r_max=3.0, psd_bins=12, checkpoint_seconds=0)
    return AnalysisConfig(measures=(measure,), **{**settings, **changes})


def _run(source, config, output, stream=None):
    return bw.analyse_blockwise(source, config, output=output, progress=stream)


def _block_starts(reads):
    """Indices of the reads that start a block (the PSD's distance pass may read a block
    again with a larger halo)."""
    return [i for i, read in enumerate(reads) if i == 0 or read[:2] != reads[i - 1][:2]]


@pytest.fixture(scope="module")
def references():
    """Per resumable measure: the uninterrupted result and the boxes it read."""
    out = {}
    for measure in bw.RESUMABLE:
        source = Recording(IMAGES["random"])
        out[measure] = (getattr(_run(source, _config(measure), None), measure), source.reads)
    return out


def _killed(tmp_path, measure, at, config=None, **source_options):
    """A run of ``measure`` killed before its read ``at``; its output path."""
    output = tmp_path / "analysis.h5"
    with pytest.raises(Killed):
        _run(Recording(IMAGES["random"], kill_at=at, **source_options),
             config or _config(measure), output)
    return output


@pytest.mark.parametrize("share", [0.3, 0.8])
@pytest.mark.parametrize("measure", bw.RESUMABLE)
def test_a_killed_measure_resumes_after_its_checkpointed_blocks(tmp_path, references, measure,
                                                                share):
    reference, reads = references[measure]
    starts = _block_starts(reads)
    at = starts[int(share * len(starts))]             # psd: 0.3 distance pass, 0.8 thickness
    output = _killed(tmp_path, measure, at)
    assert blocks_path(partial_folder(output), measure).exists()
    assert not (partial_folder(output) / f"{measure}.h5").exists()

    source, stream = Recording(IMAGES["random"]), io.StringIO()
    result = _run(source, _config(measure), output, stream)
    assert source.reads == reads[at:]                  # the blocks before the kill: not again
    assert_same_tree(getattr(result, measure), reference, measure)
    done = starts.index(at) - (len(starts) // 2 if measure == "psd" and share > 0.5 else 0)
    assert done > 0
    assert "blocks (from the checkpoint)" in stream.getvalue()
    assert f"pass after {done} of " in stream.getvalue()
    if measure != "psd":  # the pass's last progress line counts the blocks of this run
        n = len(starts)
        assert f"analysis[{measure} blocks]: {n - done}/{n - done}, " in stream.getvalue()
        assert f"ETA 0 s, of_pass={n}/{n}" in stream.getvalue()
    assert f"measure={measure}, block={BLOCK}, reused=0, resumed_blocks=" in stream.getvalue()
    assert not blocks_path(partial_folder(output), measure).exists()   # the measure is saved
    assert (partial_folder(output) / f"{measure}.h5").exists()


def test_the_psd_thickness_pass_resumes_with_the_distances_of_the_first(tmp_path, references):
    reference, reads = references["psd"]
    starts = _block_starts(reads)
    at = starts[len(starts) // 2 + 3]                  # 3 blocks into the thickness pass
    output = _killed(tmp_path, "psd", at)
    stream = io.StringIO()
    source = Recording(IMAGES["random"])
    result = _run(source, _config("psd"), output, stream).psd
    assert source.reads == reads[at:]
    assert_same_tree(result, reference, "psd")
    n = len(starts) // 2
    assert f"resuming its distance pass after {n} of {n} blocks" in stream.getvalue()
    assert f"resuming its thickness pass after 3 of {n} blocks" in stream.getvalue()
    assert f"resumed_blocks={n + 3}" in stream.getvalue()


class Clock:
    """A wall clock that the recording source advances."""

    def __init__(self):
        self.now = 0.0

    def monotonic(self):
        return self.now


def test_checkpoints_follow_the_interval(tmp_path, references, monkeypatch):
    _, reads = references["s2"]
    clock = Clock()
    monkeypatch.setattr(blockresume, "time", types.SimpleNamespace(
        monotonic=clock.monotonic, perf_counter=clock.monotonic))
    config = _config("s2", checkpoint_seconds=3.0)
    output = _killed(tmp_path, "s2", 11, config=config, clock=clock)   # saved after 3, 6, 9
    source = Recording(IMAGES["random"])
    _run(source, config, output)
    assert source.reads == reads[9:]


def test_no_checkpoint_with_a_null_interval(tmp_path, references):
    _, reads = references["s2"]
    config = _config("s2", checkpoint_seconds=None)
    output = _killed(tmp_path, "s2", 20, config=config)
    assert not blocks_path(partial_folder(output), "s2").exists()
    source = Recording(IMAGES["random"])
    _run(source, config, output)
    assert source.reads == reads


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_ends_the_measure_after_its_block_with_a_checkpoint(
        tmp_path, references, stage_handlers, signum):
    reference, reads = references["types"]
    config = _config("types", checkpoint_seconds=1e9)
    output = tmp_path / "analysis.h5"
    with pytest.raises(contract.Interrupted) as raised:
        _run(Recording(IMAGES["random"], kill_at=20, signum=signum), config, output)
    assert raised.value.signum == signum
    contract.install_signal_handlers()                 # the signal acted on
    source = Recording(IMAGES["random"])
    result = _run(source, config, output)
    assert source.reads == reads[21:]                  # the block the signal came in: saved
    assert_same_tree(result.types, reference, "types")


@pytest.mark.parametrize("change", ["image", "config"])
def test_a_checkpoint_of_another_image_or_config_is_said_and_ignored(tmp_path, references,
                                                                     change):
    reference, reads = references["s2"]
    output = _killed(tmp_path, "s2", 20)
    config = _config("s2", connectivity=26) if change == "config" else _config("s2")
    source, stream = Recording(IMAGES["random"], sha="image-b" if change == "image"
                               else "image-a"), io.StringIO()
    result = _run(source, config, output, stream)
    assert source.reads == reads
    assert_same_tree(result.s2, reference, "s2")
    assert ("analysis: s2: the checkpoint s2.blocks.h5 is not used: it was made for another "
            "image or config; computing s2 from its first block") in stream.getvalue()


def test_a_checkpoint_of_other_code_is_named(tmp_path, references, monkeypatch):
    _, reads = references["minkowski"]
    other = dataclasses.replace(blockresume.code_version(), commit="0" * 40)
    with monkeypatch.context() as patch:
        patch.setattr(blockresume, "code_version", lambda: other)
        output = _killed(tmp_path, "minkowski", 20, config=_config("minkowski", psd_bins=7))
    source, stream = Recording(IMAGES["random"]), io.StringIO()
    _run(source, _config("minkowski"), output, stream)
    assert source.reads == reads
    assert f"is not used: it was made by other code ({other.describe()}; this run: " \
        in stream.getvalue()


def test_a_checkpoint_cut_in_other_blocks_is_said_and_ignored(tmp_path):
    path = tmp_path / "s2.blocks.h5"
    with pytest.raises(Killed):
        bw.blockwise_s2(Recording(IMAGES["random"], kill_at=20), 6, (True, False, True), 3.0,
                        checkpoint=MeasureCheckpoint(path, "key", "s2", 0, progress=None))
    stream = io.StringIO()
    reference = bw.blockwise_s2(Recording(IMAGES["random"]), 5, (True, False, True), 3.0)
    source = Recording(IMAGES["random"])
    result = bw.blockwise_s2(source, 5, (True, False, True), 3.0, checkpoint=MeasureCheckpoint(
        path, "key", "s2", 0, progress=stream))
    assert len(source.reads) == len(source.blocks(5))
    assert_same_tree(result, reference)
    assert ("the checkpoint of its blocks pass is not used: it was cut as {'block': [6, 6, 6], "
            "'blocks': 48}, this run as {'block': [5, 5, 5], 'blocks': 80}; the pass starts "
            "from its first block") in stream.getvalue()


@pytest.mark.parametrize("damage", ["truncated", "garbage", "flipped"])
def test_a_damaged_checkpoint_is_said_and_ignored(tmp_path, references, damage):
    reference, reads = references["psd"]
    output = _killed(tmp_path, "psd", _block_starts(reads)[30])
    path = blocks_path(partial_folder(output), "psd")
    data = bytearray(path.read_bytes())
    if damage == "truncated":
        data = data[:len(data) // 2]
    elif damage == "garbage":
        data = bytearray(b"not a checkpoint" * 10)
    else:                                   # one byte of the saved distance table inverted
        with h5py.File(path) as f:
            offset = f["passes/0/state/counts"].id.get_chunk_info(0).byte_offset
        data[offset] ^= 0xFF
    path.write_bytes(bytes(data))
    source, stream = Recording(IMAGES["random"]), io.StringIO()
    result = _run(source, _config("psd"), output, stream)
    assert source.reads == reads
    assert_same_tree(result.psd, reference, "psd")
    assert "analysis: psd: the checkpoint psd.blocks.h5 is not used: it cannot be read (" \
        in stream.getvalue()
    assert "computing psd from its first block" in stream.getvalue()


@pytest.mark.parametrize("value", [-1, "60", True, float("nan"), float("inf"), [60]])
def test_bad_checkpoint_seconds_are_refused(value):
    with pytest.raises(ConfigError, match=r"analysis\.checkpoint_seconds: got .*allowed: null "
                                          r"\(no checkpoints within a blockwise measure\) or a "
                                          r"finite number of seconds >= 0"):
        AnalysisConfig.from_mapping({"checkpoint_seconds": value})


def test_the_interval_is_not_part_of_the_key_of_saved_measures():
    assert run_key("x", AnalysisConfig(checkpoint_seconds=0)) == run_key("x", AnalysisConfig())
    assert AnalysisConfig.from_mapping({"checkpoint_seconds": 5}).checkpoint_seconds == 5.0
    assert AnalysisConfig.from_mapping({"checkpoint_seconds": None}).checkpoint_seconds is None
