"""The blockwise (out-of-core) analysis equals the in-memory one, measure by measure.

Images: a smoothed random field with two solid types, a Boolean model of balls and a
sparse pore phase of many small clusters; shapes that no block size divides; periodic,
non-periodic and mixed; blocks smaller than the image (also non-cubic) and one block
larger than it.
"""
import dataclasses
import io
import json

import numpy as np
import pytest
from scipy import ndimage

from analysis import (
    AnalysisConfig,
    analyse,
    chord_length_distribution,
    connected_porosity,
    minkowski_functionals,
    pore_size_distribution,
    porosity,
    two_point_correlation,
    type_statistics,
)
from analysis import blockwise as bw
from analysis import checkpoint as ckpt
from analysis.blocks import ArraySource, FileSource
from analysis.cli import main
from pipeline_common import ConfigError, ResourceError
from voxelize.io import VoxelImage, write_image

from .conftest import boolean_model

PERIODIC = [(True, True, True), (False, False, False), (True, False, True)]
BLOCKS = [5, (4, 9, 6), 64]
H = 0.5


def _random_types(shape, seed):
    rng = np.random.default_rng(seed)
    field = ndimage.uniform_filter(rng.random(shape), 3, mode="wrap")
    solid_type = 1 + (rng.random(shape) < 0.3)
    return np.where(field > np.median(field), 0, solid_type).astype(np.uint8)


def _boolean(seed):
    pore, _ = boolean_model(26, 3.0, 0.45, np.random.default_rng(seed))
    return (~pore[:, :23, :21]).astype(np.uint8)      # cut: not periodic any more, odd shape


def _sparse(shape, seed):
    rng = np.random.default_rng(seed)
    return (rng.random(shape) > 0.2).astype(np.uint8)  # pore 20 %: many small clusters


IMAGES = {"random": _random_types((23, 19, 17), 1), "boolean": _boolean(7),
          "sparse": _sparse((13, 17, 11), 3)}


@pytest.fixture(params=list(IMAGES))
def labels(request):
    return IMAGES[request.param]


@pytest.mark.parametrize("periodic", PERIODIC)
@pytest.mark.parametrize("block", BLOCKS)
def test_porosity_minkowski_types_chords_equal_in_memory(labels, periodic, block):
    pore = labels == 0
    source = ArraySource(labels, H, periodic, ("grains", "fines"))
    got, ref = bw.blockwise_porosity(source, block), porosity(pore)
    assert got.total == ref.total
    for a, b in zip(got.profiles, ref.profiles):
        np.testing.assert_array_equal(a, b)
    for connectivity in (6, 26):
        _assert_same(bw.blockwise_minkowski(source, block, connectivity, periodic),
                     minkowski_functionals(pore, H, connectivity, periodic))
    got, ref = bw.blockwise_types(source, block, periodic), type_statistics(
        labels, H, ("grains", "fines"), periodic)
    assert got.names == ref.names
    np.testing.assert_array_equal(got.fraction, ref.fraction)
    np.testing.assert_array_equal(got.interface, ref.interface)
    for axis, got in enumerate(bw.blockwise_chords(source, block, periodic)):
        _assert_same(got, chord_length_distribution(pore, axis, H, periodic[axis]))


@pytest.mark.parametrize("periodic", PERIODIC)
@pytest.mark.parametrize("block", BLOCKS)
@pytest.mark.parametrize("connectivity", [6, 26])
def test_connectivity_equals_in_memory(labels, periodic, block, connectivity):
    pore = labels == 0
    got = bw.blockwise_connectivity(ArraySource(labels, H, periodic), block, connectivity,
                                    periodic)
    ref = connected_porosity(pore, connectivity, periodic)
    _assert_same(got, ref)
    if labels is IMAGES["sparse"] and connectivity == 6:   # many clusters, ties in size
        assert ref.n_clusters > 50 and len(set(ref.cluster_volume)) < ref.n_clusters / 2


def test_connectivity_wraps_across_block_and_periodic_faces():
    """Known answer: a pore tube along x and a chain of voxels meeting only at edges,
    both through three blocks along x (and, with periodic x, across the x faces)."""
    labels = np.ones((12, 7, 7), np.uint8)
    labels[:, 3, 3] = 0                                   # tube: 6-connected
    for i in range(12):
        labels[i, 5 + i % 2, 0] = 0                       # chain: 26-connected only
    for periodic in ((True, False, False), (False, False, False)):
        source = ArraySource(labels, 1.0, periodic)
        got = bw.blockwise_connectivity(source, 5, 6, periodic)
        _assert_same(got, connected_porosity(labels == 0, 6, periodic))
        assert got.cluster_volume.tolist() == [12] + [1] * 12
        assert got.spanning[:, 0].tolist() == [True] + [False] * 12
        got = bw.blockwise_connectivity(source, 5, 26, periodic)
        _assert_same(got, connected_porosity(labels == 0, 26, periodic))
        assert got.cluster_volume.tolist() == [12, 12]
        assert got.spanning.tolist() == [[True, False, False]] * 2


@pytest.mark.parametrize("periodic", PERIODIC)
@pytest.mark.parametrize("block", [5, (4, 9, 6)])
def test_s2_pair_counts_exact_and_equal_in_memory_to_float32_rounding(labels, periodic, block):
    pore = labels == 0
    source = ArraySource(labels, H, periodic)
    got = bw.blockwise_s2(source, block, periodic, r_max=4 * H)
    ref = two_point_correlation(pore, H, periodic, r_max=4 * H)
    np.testing.assert_array_equal(got.count, ref.count)
    np.testing.assert_array_equal(got.r, ref.r)
    np.testing.assert_allclose(got.radial, ref.radial, rtol=1e-6, atol=1e-7)
    for axis in ("axis_x", "axis_y", "axis_z"):
        np.testing.assert_allclose(getattr(got, axis), getattr(ref, axis), rtol=1e-6,
                                   atol=1e-7, equal_nan=True)
    # the blockwise pair counts are exact: direct sums over the pairs, to the last bit
    for axis, line in enumerate((got.axis_x, got.axis_y, got.axis_z)):
        for lag in range(1, 5):
            assert line[lag] == _pair_mean(pore, axis, lag, periodic[axis])


def _pair_mean(pore, axis, lag, periodic):
    """P(x and x + lag e_axis both pore), by a direct count of the pairs."""
    if periodic:
        both = pore & np.roll(pore, -lag, axis=axis)
    else:
        n = pore.shape[axis]
        both = np.take(pore, range(n - lag), axis=axis) & np.take(pore, range(lag, n), axis=axis)
    return int(both.sum()) / both.size


@pytest.mark.parametrize("periodic", PERIODIC)
@pytest.mark.parametrize("block", [5, (4, 9, 6), 64])
def test_psd_equals_in_memory(labels, periodic, block, painter):
    pore = labels == 0
    source = ArraySource(labels, H, periodic)
    got = bw.blockwise_psd(source, block, periodic, bins=17,
                           thickness_block=6 if block == 5 else None)
    ref = pore_size_distribution(pore, H, periodic, bins=17)
    for name in ("radius_edges", "volume_fraction", "cumulative", "distance_fraction"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    values, counts = np.unique(ref.local_thickness[pore], return_counts=True)
    np.testing.assert_array_equal(got.thickness_values, values)
    np.testing.assert_array_equal(got.thickness_counts, counts)
    values, counts = np.unique(ref.distance[pore], return_counts=True)
    np.testing.assert_array_equal(got.distance_values, values)
    np.testing.assert_array_equal(got.distance_counts, counts)
    assert got.max_radius == ref.max_radius
    for q in (0.0, 0.1, 0.5, 0.9, 1.0):
        assert got.quantile(q) == ref.quantile(q)
    # means: the same values summed in another order
    assert got.mean_radius == pytest.approx(ref.mean_radius, rel=1e-12)
    assert got.mean_distance == pytest.approx(ref.mean_distance, rel=1e-12)


def test_psd_halo_grows_to_a_far_solid():
    """One solid voxel in a large pore box: the nearest solid lies far outside the first
    halo, so the distance pass must grow it (non-periodic and periodic)."""
    labels = np.zeros((15, 13, 11), np.uint8)
    labels[2, 3, 4] = 1
    for periodic in (False, True):
        got = bw.blockwise_psd(ArraySource(labels, 1.0, periodic), 6, periodic, bins=9)
        ref = pore_size_distribution(labels == 0, 1.0, periodic, bins=9)
        np.testing.assert_array_equal(got.volume_fraction, ref.volume_fraction)
        assert got.max_radius == ref.max_radius > 6
    with pytest.raises(ValueError, match="no solid voxel"):
        bw.blockwise_psd(ArraySource(np.zeros((6, 6, 6), np.uint8)), 4)


@pytest.mark.parametrize("periodic", [True, False])
def test_full_analysis_from_a_file_equals_in_memory(tmp_path, periodic):
    labels = IMAGES["random"]
    path = tmp_path / "image.h5"
    write_image(path, labels, voxel_size=H, periodic=(periodic,) * 3,
                type_names=["grains", "fines"])
    config = AnalysisConfig(s2_r_max=3.0, psd_bins=12, block=6)
    with FileSource(path) as source:
        assert source.chunks == labels.shape
        got = bw.analyse_blockwise(source, config, progress=None).scalars()
    image = VoxelImage(labels=labels, voxel_size=H, origin=np.zeros(3),
                       periodic=np.array((periodic,) * 3), type_names=("grains", "fines"))
    ref = analyse(image, config, progress=None).scalars()
    assert set(got) == set(ref)
    for key, value in ref.items():
        if key.startswith("seconds_"):
            continue
        if key.startswith("s2_"):
            assert got[key] == pytest.approx(value, rel=1e-5), key
        elif key in ("psd_mean_radius", "edt_mean"):
            assert got[key] == pytest.approx(value, rel=1e-12), key
        else:
            assert got[key] == value, key


def test_cli_goes_blockwise_over_the_budget_with_the_same_outputs(tmp_path, monkeypatch):
    labels = np.tile(IMAGES["random"], (4, 4, 2))             # 92 x 76 x 34
    path = tmp_path / "image.h5"
    write_image(path, labels, voxel_size=H, type_names=["grains", "fines"])
    calls = []
    blockwise = bw.analyse_blockwise
    monkeypatch.setattr(bw, "analyse_blockwise",
                        lambda *a, **k: calls.append(a[1]) or blockwise(*a, **k))
    outputs = {}
    for name, section in {"memory": {"blockwise": False},
                          "blockwise": {"memory": "2MiB", "block": 16}}.items():
        section.update(s2_r_max=2.0, psd_bins=8, measures=["porosity", "connectivity",
                                                             "minkowski", "chords", "psd"])
        study = tmp_path / f"{name}.json"
        study.write_text(json.dumps({"analysis": section}))
        js = tmp_path / f"{name}.out.json"
        assert main([str(path), "--config", str(study), "-o", str(tmp_path / f"{name}.h5"),
                     "--json", str(js), "--quiet"]) == 0
        outputs[name] = json.loads(js.read_text())
    assert [c.memory for c in calls] == ["2MiB"]       # only the second run went blockwise
    assert set(outputs["blockwise"]) == set(outputs["memory"])
    for key, value in outputs["memory"].items():
        if key in ("psd_mean_radius", "edt_mean"):
            assert outputs["blockwise"][key] == pytest.approx(value, rel=1e-12)
        elif not key.startswith("seconds_"):
            assert outputs["blockwise"][key] == value, key


def test_auto_choice_follows_the_budget():
    shape = (512, 512, 512)
    config = AnalysisConfig(memory="8GiB")
    assert bw.memory_estimate(shape, config, (True,) * 3)["peak"] < 8 * 2**30
    assert not bw.uses_blockwise(shape, config, (True,) * 3, 1.0)
    assert bw.uses_blockwise(shape, AnalysisConfig(memory="256MiB"), (True,) * 3, 1.0)
    assert bw.uses_blockwise(shape, AnalysisConfig(memory="8GiB", blockwise=True),
                             (True,) * 3, 1.0)
    assert not bw.uses_blockwise((2048,) * 3, AnalysisConfig(blockwise=False), (True,) * 3,
                                 1.0)


def test_blocks_fit_the_budget_and_the_refusal_names_the_need():
    shape, chunks = (768, 768, 768), (64, 64, 64)
    config = AnalysisConfig(memory="256MiB", s2_r_max=16.0)
    plan = bw.blockwise_estimate(shape, chunks, config, (True,) * 3, 1.0, 256 * 2**20)
    assert set(plan) == set(config.measures)
    for measure, entry in plan.items():
        assert entry["bytes"] <= 256 * 2**20, measure
        assert entry["block"] % 64 == 0, measure
        bigger = bw.measure_bytes(measure, entry["block"] + 64, shape, config, (True,) * 3, 1.0)
        assert bigger > 256 * 2**20 or entry["block"] >= max(shape), measure
    with pytest.raises(ResourceError, match="blockwise s2 .* needs about"):
        bw.blockwise_estimate(shape, chunks, AnalysisConfig(measures=["s2"]), (True,) * 3, 1.0,
                              256 * 2**20)                # default r_max: half the edge


def test_blockwise_refuses_save_fields():
    with pytest.raises(ConfigError, match="analysis.save_fields"):
        bw.analyse_blockwise(ArraySource(IMAGES["random"]), AnalysisConfig(save_fields=True),
                             progress=None)


@pytest.mark.parametrize("key, value, fragment", [
    ("memory", "8GB", "GiB"), ("memory", -3, "positive number of MiB"),
    ("memory", True, "MiB"), ("blockwise", "yes", '"auto", true or false'),
    ("block", 1, ">= 2"), ("block", 8.5, "integer"),
])
def test_config_errors_of_the_blockwise_keys(key, value, fragment):
    with pytest.raises(ConfigError) as info:
        AnalysisConfig.from_mapping({key: value})
    assert f"analysis.{key}" in str(info.value) and fragment in str(info.value)
    assert repr(value) in str(info.value)
    with pytest.raises(ConfigError, match="only one of"):
        AnalysisConfig(memory="1GiB", memory_limit_gib=1.0)
    assert AnalysisConfig(memory="1.5GiB").budget_bytes == 3 * 2**29
    assert AnalysisConfig(memory=256).budget_bytes == 256 * 2**20


def test_boxes_wrap_and_clip():
    labels = np.arange(4 * 5 * 6, dtype=np.uint8).reshape(4, 5, 6)
    source = ArraySource(labels)
    box, core = source.read_box((0, 1, 4), (2, 3, 6), (True, False, True), 3, 2)
    idx = [np.arange(-3, 4) % 4, np.arange(0, 5), np.arange(1, 8) % 6]
    np.testing.assert_array_equal(box, labels[np.ix_(*idx)])
    np.testing.assert_array_equal(box[core], labels[0:2, 1:3, 4:6])
    blocks = source.blocks((3, 5, 4))
    assert blocks[0] == ((0, 0, 0), (3, 5, 4)) and blocks[-1] == ((3, 0, 4), (4, 5, 6))
    assert len(blocks) == 4


def _assert_same(got, ref):
    for field in dataclasses.fields(ref):
        a, b = getattr(got, field.name), getattr(ref, field.name)
        if isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=field.name)
        else:
            assert a == b, field.name


def test_a_rerun_reuses_the_measures_a_blockwise_run_finished(tmp_path, monkeypatch):
    path = tmp_path / "image.h5"
    write_image(path, IMAGES["random"], voxel_size=H, type_names=["grains", "fines"])
    config = AnalysisConfig(s2_r_max=3.0, psd_bins=12, block=6, blockwise=True)
    output = tmp_path / "analysis.h5"
    first = bw.analyse_image_file(path, config, output, progress=None)
    folder = ckpt.partial_folder(output)
    assert sorted(p.stem for p in folder.glob("*.h5")) == sorted(config.measures)

    def no_work(*args, **kwargs):
        raise AssertionError("a saved measure was computed again")

    for runner in ("porosity", "minkowski", "types", "chords", "connectivity", "s2", "psd"):
        monkeypatch.setattr(bw, f"blockwise_{runner}", no_work)
    again = bw.analyse_image_file(path, config, output, progress=None)
    assert again.seconds == first.seconds       # the timings of the run that computed them
    assert again.scalars() == first.scalars()
    np.testing.assert_array_equal(again.psd.volume_fraction, first.psd.volume_fraction)
    with pytest.raises(AssertionError, match="computed again"):
        bw.analyse_image_file(path, config, output, progress=None, fresh=True)


def test_blockwise_and_in_memory_runs_do_not_reuse_each_others_measures(tmp_path):
    path = tmp_path / "image.h5"
    write_image(path, IMAGES["random"], voxel_size=H, type_names=["grains", "fines"])
    config = AnalysisConfig(s2_r_max=3.0, measures=("porosity", "s2"))
    output = tmp_path / "analysis.h5"
    bw.analyse_image_file(path, dataclasses.replace(config, blockwise=False), output,
                          progress=None)
    stream = io.StringIO()
    bw.analyse_image_file(path, dataclasses.replace(config, blockwise=True), output,
                          progress=stream)
    assert "reused=1" not in stream.getvalue() and stream.getvalue().count("reused=0") == 2
