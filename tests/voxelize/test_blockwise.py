"""Blockwise writing equals the in-memory image; the file, its sidecar, and the CLI."""
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from packing.io import Packing, write
from pipeline_common import file_sha256
from voxelize import partial_volume, read_image, voxelize, voxelize_to_file
from voxelize.blockwise import plan_batches
from voxelize.cli import main
from voxelize.core import prepare
from voxelize.io import COMPRESSIONS


def _spheres(seed=2, n=60, box=24.0):
    rng = np.random.default_rng(seed)
    return (rng.random((n, 3)) * box, 10 ** rng.uniform(-0.3, 0.6, n),
            rng.integers(0, 2, n).astype(np.int32), np.full(3, box))


@pytest.mark.parametrize("region", [None, (-5.0, 3.0, 20.0, 17.0, 21.0, 30.0)])
def test_blockwise_equals_in_memory(tmp_path, region):
    center, radius, types, box = _spheres()
    h = 0.2
    expected = voxelize(center, radius, box, h, types=types, region=region)
    # Tiny batches (one chunk each) and blocks that do not divide the image: many of both.
    summary = voxelize_to_file(tmp_path / "i.h5", center, radius, box, h, types=types,
                               region=region, type_names=["big", "small"], block_size=24,
                               batch_bytes=1, partial_volume=True, subsamples=2,
                               show_progress=False)
    assert len(plan_batches(expected.shape, 1, 1)) >= 4
    image = read_image(tmp_path / "i.h5")
    np.testing.assert_array_equal(image.labels, expected)
    assert image.type_names == ("big", "small")
    assert summary.solid_fraction_voxels == pytest.approx(np.count_nonzero(expected) / expected.size)
    assert image.attrs["solid_fraction_voxels"] == summary.solid_fraction_voxels
    with h5py.File(tmp_path / "i.h5") as f:
        np.testing.assert_array_equal(
            f["solid_fraction"][()],
            partial_volume(center, radius, box, h, subsamples=2, region=region))
        plist = f["image"].id.get_create_plist()
        assert f["image"].chunks == tuple(min(64, n) for n in expected.shape)
        # compression (gzip, built into every HDF5) first, then the checksum over the
        # compressed chunk
        assert [plist.get_filter(i)[0] for i in range(plist.get_nfilters())] == [
            h5py.h5z.FILTER_DEFLATE, h5py.h5z.FILTER_FLETCHER32]
        # the x-fastest view of the sidecar holds the same voxels
        np.testing.assert_array_equal(f["xdmf/image"][()], expected.transpose(2, 1, 0))
        np.testing.assert_array_equal(f["xdmf/solid_fraction"][()],
                                      f["solid_fraction"][()].transpose(2, 1, 0))
    assert abs(image.attrs["solid_fraction_continuum"] - summary.solid_fraction_voxels) < 0.01
    assert image.attrs["solid_fraction_continuum_error"] > 0


@pytest.mark.parametrize("compression_name", sorted(COMPRESSIONS))
def test_every_filter_writes_the_in_memory_image(tmp_path, compression_name):
    """Chunks compressed in threads and stored directly (or by HDF5, for Blosc) read back
    as the in-memory image, its partial volume and their x-fastest views; the image is 80³,
    so the chunks of 64 leave edge chunks, and small batches split y and z as well."""
    center, radius, types, box = _spheres(n=40)
    h = 0.3
    expected = voxelize(center, radius, box, h, types=types)
    fraction = partial_volume(center, radius, box, h, subsamples=2)
    batch_bytes = 64 * 64 * 80 * 20  # 26 bytes per voxel: batches of 64³ and edge ones
    assert len({lo[1] for lo, _ in plan_batches(expected.shape, 26, batch_bytes)}) == 2
    voxelize_to_file(tmp_path / "i.h5", center, radius, box, h, types=types,
                     partial_volume=True, subsamples=2, batch_bytes=batch_bytes,
                     compression_name=compression_name, show_progress=False)
    with h5py.File(tmp_path / "i.h5") as f:
        np.testing.assert_array_equal(f["image"][()], expected)
        np.testing.assert_array_equal(f["solid_fraction"][()], fraction)
        np.testing.assert_array_equal(f["xdmf/image"][()], expected.transpose(2, 1, 0))
        np.testing.assert_array_equal(f["xdmf/solid_fraction"][()], fraction.transpose(2, 1, 0))


def test_rasterizer_refuses_a_strided_output():
    center, radius, types, box = _spheres()
    rasterizer = prepare(center, radius, box, 1.0)
    with pytest.raises(ValueError, match="C-contiguous"):
        rasterizer.labels((0, 0, 0), (4, 4, 4), out=np.zeros((4, 4, 8), np.uint8)[:, :, ::2])


def test_batches_cover_the_image_once():
    shape = (130, 70, 300)
    seen = np.zeros(shape, np.int8)
    for budget in (1, 64**3 * 2, 10**6, 10**9):
        seen[...] = 0
        for lo, hi in plan_batches(shape, 1, budget):
            seen[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] += 1
        assert np.all(seen == 1)


def test_xdmf_sidecar_describes_the_image(tmp_path):
    center, radius, types, box = _spheres(n=10)
    voxelize_to_file(tmp_path / "i.h5", center, radius, box, 0.5, region=(1, 2, 3, 11, 8, 7),
                     show_progress=False)
    root = ET.parse(tmp_path / "i.xdmf").getroot()
    topology = root.find(".//Topology")
    assert topology.get("TopologyType") == "3DCoRectMesh"
    # XDMF order, slowest first, over the x-fastest view: z, y, x
    assert topology.get("Dimensions") == "9 13 21"
    origin, spacing = root.findall(".//Geometry/DataItem")
    assert [float(v) for v in origin.text.split()] == [3.0, 2.0, 1.0]
    assert [float(v) for v in spacing.text.split()] == [0.5] * 3
    item = root.find(".//Attribute/DataItem")
    assert item.text == "i.h5:/xdmf/image" and item.get("Dimensions") == "8 12 20"


def test_cli_writes_image_sidecar_and_slices(tmp_path, capsys):
    center, radius, types, box = _spheres()
    packing = Packing(center=center, radius=radius, type=types, box=box,
                      periodic=np.array([True, True, False]), type_names=("big", "small"),
                      sigma_max=np.zeros(2), k=np.ones(2), seed=3)
    write(packing, tmp_path / "p.h5")
    study = tmp_path / "study.yaml"
    study.write_text("voxelize:\n  voxel_size: [0.4]\n  block_size: 16\n  batch_mib: 0.001\n")
    rc = main([str(tmp_path / "p.h5"), "--config", str(study), "-o", str(tmp_path / "i.h5"),
               "--slice-png", str(tmp_path / "s.png"), "--region", "0", "0", "0", "24", "24",
               "12"])
    assert rc == 0
    image = read_image(tmp_path / "i.h5")
    np.testing.assert_array_equal(
        image.labels, voxelize(center, radius, box, 0.4, types=types,
                               periodic=(True, True, False), region=(0, 0, 0, 24, 24, 12)))
    assert image.attrs["source"] == file_sha256(tmp_path / "p.h5")
    assert image.periodic.tolist() == [True, True, False]
    assert json.loads(image.attrs["config"])["block_size"] == 16
    assert (tmp_path / "i.xdmf").exists()
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "solid fraction" in capsys.readouterr().err


def test_cli_region_flag_overrides_and_bad_input_exits_2(tmp_path, capsys):
    center, radius, types, box = _spheres(n=5)
    write(Packing(center=center, radius=radius, type=np.zeros(5, np.int32), box=box,
                  periodic=np.array([True, True, False])), tmp_path / "p.h5")
    rc = main([str(tmp_path / "p.h5"), "--voxel-size", "0.5", "--region", "0", "0", "-1",
               "5", "5", "5", "-o", str(tmp_path / "i.h5")])
    assert rc == 2
    assert "non-periodic axis z" in capsys.readouterr().err
    assert not (tmp_path / "i.h5").exists()
    study = tmp_path / "study.yaml"
    study.write_text("voxelize:\n  voxel_size: [1.0, 0.5]\n")
    assert main([str(tmp_path / "p.h5"), "--config", str(study), "-o",
                 str(tmp_path / "i.h5")]) == 2
    assert "a single value when --voxel-size is not given" in capsys.readouterr().err
    (tmp_path / "bad.h5").write_bytes(b"not hdf5")
    assert main([str(tmp_path / "bad.h5"), "--voxel-size", "1", "-o",
                 str(tmp_path / "i.h5")]) == 2
    assert "cannot be opened as HDF5" in capsys.readouterr().err


def test_vtk_xdmf_reader_opens_the_image(tmp_path):
    """VTK's XDMF reader (what ParaView uses) reads the sidecar without plugins: same voxels,
    our x, y, z as its X, Y, Z (VTK's cells run x fastest)."""
    pytest.importorskip("vtkmodules.vtkIOXdmf2")
    center, radius, types, box = _spheres(n=12)
    labels = voxelize(center, radius, box, 0.5, types=types, region=(-2, 0, 1, 10, 8, 7))
    voxelize_to_file(tmp_path / "i.h5", center, radius, box, 0.5, types=types,
                     region=(-2, 0, 1, 10, 8, 7), show_progress=False)
    script = (
        "import sys; import numpy as np\n"
        "from vtkmodules.vtkIOXdmf2 import vtkXdmfReader\n"
        "from vtkmodules.util.numpy_support import vtk_to_numpy\n"
        "r = vtkXdmfReader(); r.SetFileName(sys.argv[1]); r.Update()\n"
        "o = r.GetOutputDataObject(0)\n"
        "np.save(sys.argv[2], vtk_to_numpy(o.GetCellData().GetArray('image')))\n"
        "print(*o.GetBounds())\n")
    env = {k: v for k, v in os.environ.items() if k != "HDF5_PLUGIN_PATH"}
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path / "i.xdmf"),
                           str(tmp_path / "v.npy")], env=env, capture_output=True, text=True,
                          timeout=120, check=True)
    bounds = [float(v) for v in done.stdout.split()[-6:]]
    assert bounds == [-2.0, 10.0, 0.0, 8.0, 1.0, 7.0]
    np.testing.assert_array_equal(np.load(tmp_path / "v.npy"), labels.ravel(order="F"))
