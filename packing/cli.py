"""Command line: ``python -m packing CONFIG -o OUT.h5 [--checkpoint CKPT.h5] [--resume CKPT.h5]
[--log FILE] [--interval SECONDS]``.

``CONFIG`` is a whole study config (its ``packing:`` section is used) or a packing section,
YAML or JSON. Progress lines (step, rate, converged fraction, max overlap; an ETA only for a
stage of a fixed step count) go to stderr and, with ``--log``, to the log file with the stage
summaries. ``--checkpoint`` writes
checkpoints (each stage end and every ``checkpoint_every`` steps); ``--resume`` continues from
one (both may name the same file).

Under MPI: ``mpiexec -n R python -m mpi4py -m packing CONFIG -o OUT.h5 ...`` runs the packing
domain-decomposed over ``MPI.COMM_WORLD``; only rank 0 prints, logs and writes. An error of
the config or the input ends every rank with status 2 (exit codes:
:mod:`pipeline_common.contract`); SIGINT/SIGTERM end every rank after the same step, with a
last checkpoint when ``--checkpoint`` is given (130/143); an uncaught exception on one rank
ends the job through ``python -m mpi4py`` (``MPI_Abort``) instead of leaving the others
waiting. Ranks × numba threads are kept within the node's cores: each rank uses at most
(cores / ranks on its node) threads (and at most ``NUMBA_NUM_THREADS``).
"""
from __future__ import annotations

import argparse
import logging
import os
import sys

import numba

from pipeline_common import add_version_option, check_outputs, run_stage

from .acceptance import accept
from .config import load
from .engine import run
from .io import write
from .rcp_estimate import compaction_target_warnings

#: Bytes per sphere of ``packing.h5`` (centre, radius, type; history and config besides) and
#: of a checkpoint (that plus the engine's state and, mid-stage, the neighbour list): rounded
#: up from 97 and 333 measured on a 2060-sphere run (docs/faults.md).
OUTPUT_BYTES_PER_SPHERE = 128
CHECKPOINT_BYTES_PER_SPHERE = 512


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m packing", description=__doc__.splitlines()[0])
    add_version_option(p)
    p.add_argument("config", help="study config or packing section (YAML or JSON)")
    p.add_argument("-o", "--output", required=True, help="output packing.h5")
    p.add_argument("--checkpoint", help="write checkpoints to this file (packing.h5 layout)")
    p.add_argument("--resume", help="continue the run saved in this checkpoint")
    p.add_argument("--log", help="also write progress and stage summaries to this file")
    p.add_argument("--interval", type=float, default=5.0,
                   help="seconds between progress lines (default 5)")
    return p


def threads_per_rank(requested: int, cores: int, ranks_on_node: int) -> int:
    """Numba threads for one rank: the requested number, at most the node's cores shared
    by its ranks, at least 1."""
    return max(1, min(requested, cores // ranks_on_node))


def main(argv=None) -> int:
    """Run the CLI under the stage contract; return the exit status
    (:mod:`pipeline_common.contract`: 2 bad config or input, 3 resources, 130/143 signals)."""
    return run_stage("packing", lambda: _main(parser().parse_args(argv)))


def _main(args) -> int:
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    root = comm.Get_rank() == 0
    cfg = load(args.config)
    n = int(cfg.counts().sum())
    check_outputs({"-o": args.output, "--checkpoint": args.checkpoint, "--log": args.log},
                  {"config": args.config, "--resume": args.resume},
                  {"-o": n * OUTPUT_BYTES_PER_SPHERE,
                   "--checkpoint": n * CHECKPOINT_BYTES_PER_SPHERE},
                  updates={"--checkpoint": "--resume"})
    ranks_on_node = comm.Split_type(MPI.COMM_TYPE_SHARED).Get_size()
    numba.set_num_threads(threads_per_rank(numba.config.NUMBA_NUM_THREADS, os.cpu_count() or 1,
                                           ranks_on_node))
    logger = logging.getLogger("packing")
    logger.setLevel(logging.INFO if root else logging.WARNING)
    if args.log and root:
        handler = logging.FileHandler(args.log, mode="w")
        handler.setFormatter(logging.Formatter("%(asctime)s %(message)s"))
        logger.addHandler(handler)
    if root:
        for warning in compaction_target_warnings(cfg):
            print(f"packing: warning: {warning}", file=sys.stderr, flush=True)
    result = run(cfg, comm, checkpoint=args.checkpoint, resume=args.resume,
                 progress_stream=sys.stderr, log_interval=args.interval)
    if not root:
        return 0
    note = accept(result, args.output)  # raises UnusableResultError (exit 4) if unconverged
    write(result, args.output)
    summary = result.config["run"]
    sizes = ", ".join(f"{name} volume {100 * entry['volume_change']:+.2f} % (radius change "
                      f"max {100 * entry['max_relative_change']:.2f} %, mean "
                      f"{100 * entry['mean_relative_change']:.2f} %, KS {entry['ks_distance']:.3f})"
                      for name, entry in summary["size_report"].items())
    line = (f"wrote {args.output}: {result.n} spheres, {result.steps} steps, "
            f"converged={result.converged}, max overlap {summary['max_overlap']:.4g}, "
            f"solid fraction {summary['solid_fraction']:.4f}, rattlers {summary['rattlers']}; "
            f"{sizes}{note}")
    aid_steps = sum(stage.get("radius_aid_steps", 0) for stage in summary["stages"])
    if aid_steps:
        line += f"; radius aid open {aid_steps} of {result.steps} steps"
    line += "".join(f"; warning: {warning}" for warning in summary.get("warnings", []))
    logger.info(line)
    print(line, file=sys.stderr)
    return 0
