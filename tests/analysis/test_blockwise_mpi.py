"""Under MPI the ranks share the blocks: 1, 2 and 3 ranks write the same analysis."""
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from analysis.blocks import FileSource
from analysis.blockwise import analyse_blockwise, analyse_image_file
from analysis.checkpoint import partial_folder
from analysis.cli import main
from analysis.config import AnalysisConfig
from pipeline_common import file_sha256, read_study_section
from voxelize.io import write_image

from .test_blockwise import IMAGES

pytestmark = pytest.mark.mpi


def _datasets(path):
    out = {}
    with h5py.File(path) as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()])
                     if isinstance(obj, h5py.Dataset) else None)
    return out


def _mpiexec():
    mpiexec = shutil.which("mpiexec", path=os.path.dirname(sys.executable))
    if mpiexec is None:
        pytest.skip("mpiexec not found beside the interpreter")
    return mpiexec


@pytest.mark.parametrize("periodic", [True, pytest.param(False, marks=pytest.mark.slow)])
def test_ranks_share_the_blocks_with_the_serial_result(tmp_path, periodic):
    mpiexec = _mpiexec()
    labels = np.tile(IMAGES["random"], (2, 1, 1))             # 46 x 19 x 17
    image = tmp_path / "image.h5"
    write_image(image, labels, voxel_size=0.5, periodic=(periodic,) * 3,
                type_names=["grains", "fines"])
    study = tmp_path / "study.yaml"
    study.write_text("analysis: {blockwise: true, block: 8, s2_r_max: 2.0, psd_bins: 9}\n")
    runs = {}
    # the serial run also fills numba's cache, so the ranks do not compile concurrently
    assert main([str(image), "--config", str(study), "-o", str(tmp_path / "1.h5"),
                 "--json", str(tmp_path / "1.json"), "--quiet"]) == 0
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    for ranks in (2, 3):
        subprocess.run([mpiexec, "-n", str(ranks), sys.executable, "-m", "mpi4py", "-m",
                        "analysis", str(image), "--config", str(study), "-o",
                        str(tmp_path / f"{ranks}.h5"), "--json", str(tmp_path / f"{ranks}.json"),
                        "--quiet"], check=True, env=env, timeout=300)
    for ranks in (1, 2, 3):
        scalars = json.loads((tmp_path / f"{ranks}.json").read_text())
        runs[ranks] = ({k: v for k, v in scalars.items() if not k.startswith("seconds_")},
                       _datasets(tmp_path / f"{ranks}.h5"))
    for ranks in (2, 3):
        assert runs[ranks][0] == runs[1][0]
        assert set(runs[ranks][1]) == set(runs[1][1])
        for name, data in runs[1][1].items():
            np.testing.assert_array_equal(runs[ranks][1][name], data, err_msg=name)
    assert runs[1][0]["n_pore_clusters"] >= 1 and "psd_r50" in runs[1][0]


def test_ranks_reuse_the_measures_a_serial_blockwise_run_finished(tmp_path):
    mpiexec = _mpiexec()
    image = tmp_path / "image.h5"
    write_image(image, IMAGES["random"], voxel_size=0.5, type_names=["grains", "fines"])
    study = tmp_path / "study.yaml"
    study.write_text("analysis: {blockwise: true, block: 8, s2_r_max: 2.0, psd_bins: 9}\n")
    assert main([str(image), "--config", str(study), "-o", str(tmp_path / "1.h5"),
                 "--json", str(tmp_path / "1.json"), "--quiet"]) == 0
    # a run killed after two measures: their partial files beside the output
    output = tmp_path / "2.h5"
    config = AnalysisConfig.from_mapping({"blockwise": True, "block": 8, "s2_r_max": 2.0,
                                          "psd_bins": 9, "measures": ["porosity", "s2"]})
    analyse_image_file(image, config, output, progress=None)
    run = subprocess.run([mpiexec, "-n", "2", sys.executable, "-m", "mpi4py", "-m", "analysis",
                          str(image), "--config", str(study), "-o", str(output), "--json",
                          str(tmp_path / "2.json")], capture_output=True, text=True,
                         env=dict(os.environ, NUMBA_NUM_THREADS="1"), timeout=300)
    assert run.returncode == 0, run.stderr
    assert "measure=porosity, block=" in run.stderr
    reused = {m for m in ("porosity", "s2", "psd", "connectivity")
              if re.search(rf"measure={m}, block=\d+, reused=1", run.stderr)}
    assert reused == {"porosity", "s2"}
    assert not partial_folder(output).exists()
    serial, ranks = (json.loads((tmp_path / f"{n}.json").read_text()) for n in (1, 2))
    assert {k: v for k, v in ranks.items() if not k.startswith("seconds_")} == \
           {k: v for k, v in serial.items() if not k.startswith("seconds_")}


class _StopSerial(BaseException):
    """Stands for SIGKILL of the serial run."""


class _CountingFile(FileSource):
    """An image.h5 read box by box that counts its box reads and can stop the run at the
    read ``stop``."""

    def __init__(self, path, stop=None):
        super().__init__(path)
        self.attrs["image_sha256"] = file_sha256(path)
        self.reads, self.stop = 0, stop

    def read_box(self, lo, hi, periodic, halo_lo=0, halo_hi=0):
        if self.reads == self.stop:
            raise _StopSerial
        self.reads += 1
        return super().read_box(lo, hi, periodic, halo_lo, halo_hi)


def test_checkpoints_within_a_measure_pass_between_serial_and_ranks(tmp_path):
    """Two ranks resume the PSD a serial run checkpointed halfway; a serial run resumes the
    S2 two stopped ranks checkpointed halfway; both give the serial result."""
    mpiexec = _mpiexec()
    image = tmp_path / "image.h5"
    write_image(image, IMAGES["random"], voxel_size=0.5, type_names=["grains", "fines"])
    study = tmp_path / "study.yaml"
    study.write_text("analysis: {blockwise: true, block: 12, s2_r_max: 2.0, psd_bins: 9,\n"
                     "           checkpoint_seconds: 0, measures: [s2, psd]}\n")  # 8 blocks
    config = AnalysisConfig.from_mapping(read_study_section(study, "analysis"))
    assert main([str(image), "--config", str(study), "-o", str(tmp_path / "1.h5"),
                 "--json", str(tmp_path / "1.json"), "--quiet"]) == 0
    serial = json.loads((tmp_path / "1.json").read_text())
    env = dict(os.environ, NUMBA_NUM_THREADS="1")

    # the serial run stopped in the PSD's distance pass (S2 saved), resumed by two ranks
    output = tmp_path / "2.h5"
    with pytest.raises(_StopSerial), _CountingFile(image, stop=8 + 5) as source:
        analyse_blockwise(source, config, output=output, progress=None)    # 8 S2 blocks
    with h5py.File(partial_folder(output) / "psd.blocks.h5") as f:
        done = int(f["passes/0"].attrs["done"])
    assert 0 < done <= 5
    run = subprocess.run([mpiexec, "-n", "2", sys.executable, "-m", "mpi4py", "-m", "analysis",
                          str(image), "--config", str(study), "-o", str(output), "--json",
                          str(tmp_path / "2.json")], capture_output=True, text=True, env=env,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert f"analysis: psd: resuming its distance pass after {done} of 8 blocks" in run.stderr
    assert re.search(r"measure=s2, block=12, reused=1", run.stderr)
    ranks = json.loads((tmp_path / "2.json").read_text())
    assert {k: v for k, v in ranks.items() if not k.startswith("seconds_")} == \
           {k: v for k, v in serial.items() if not k.startswith("seconds_")}

    # two ranks stopped in S2 after 2 rounds of 2 blocks, resumed by a serial run
    with _CountingFile(image) as source:
        analyse_blockwise(source, config, progress=None)
        uninterrupted = source.reads
    output = tmp_path / "3.h5"
    stopped = subprocess.run([mpiexec, "-n", "2", sys.executable, "-m", "mpi4py", "-m",
                              "tests.analysis.mpi_killed_blockwise", str(image), str(study),
                              str(output), "2"], capture_output=True, text=True, env=env,
                             timeout=300, cwd=Path(__file__).resolve().parents[2])
    # one line per rank; the two ranks' lines may interleave
    assert stopped.returncode == 0 and stopped.stdout.count("stopped") == 2, stopped.stderr
    with h5py.File(partial_folder(output) / "s2.blocks.h5") as f:
        assert int(f["passes/0"].attrs["done"]) == 4
    with _CountingFile(image) as source:
        result = analyse_blockwise(source, config, output=output, progress=None)
        assert source.reads == uninterrupted - 4             # S2 from block 4 on, the PSD
    assert {k: v for k, v in result.scalars().items() if not k.startswith("seconds_")} == \
           {k: v for k, v in serial.items() if not k.startswith("seconds_")}
