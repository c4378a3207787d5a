"""Run under ``mpiexec``: the blockwise analysis of IMAGE for STUDY's ``analysis:`` section,
writing beside OUTPUT, every rank stopped (as by SIGKILL) before its box read STOP.

``python -m mpi4py -m tests.analysis.mpi_killed_blockwise IMAGE STUDY OUTPUT STOP`` (from the
repository root); each rank prints ``stopped`` when it was stopped.
"""
import sys

from mpi4py import MPI

from analysis.blocks import FileSource
from analysis.blockwise import analyse_blockwise
from analysis.config import AnalysisConfig
from pipeline_common import file_sha256, read_study_section


class Stopped(BaseException):
    """Stands for SIGKILL: nothing of the run's own handles it."""


class StoppingFile(FileSource):
    """An image.h5 read box by box that stops the run at its box read ``stop``."""

    def __init__(self, path, stop):
        super().__init__(path)
        self.attrs["image_sha256"] = file_sha256(path)
        self.reads, self.stop = 0, stop

    def read_box(self, lo, hi, periodic, halo_lo=0, halo_hi=0):
        if self.reads == self.stop:
            raise Stopped
        self.reads += 1
        return super().read_box(lo, hi, periodic, halo_lo, halo_hi)


def main(image, study, output, stop) -> int:
    """Run, stopped at ``stop``; the exit status."""
    config = AnalysisConfig.from_mapping(read_study_section(study, "analysis"))
    with StoppingFile(image, int(stop)) as source:
        try:
            analyse_blockwise(source, config, comm=MPI.COMM_WORLD, output=output, progress=None)
        except Stopped:                  # a non-zero exit would make mpi4py abort the job
            print("stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
