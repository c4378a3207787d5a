"""Checkpoints of a packing run: write one, read one (checked against the config and the
rank count) and take up the run it saved.

A checkpoint is a packing file (the spheres so far, :func:`packing.io.write_checkpoint`)
plus ``/checkpoint``: the engine's state, the reservoir of spheres still to insert, the
random generator, the finished stages and, mid-stage, the stage's counters, each rank's
Verlet list and halo, and the partition. :func:`config_fingerprint` keys it to the config.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import logging

import numpy as np

from pipeline_common import InputFileError

from . import communication
from .config import PackingConfig
from .io import read_checkpoint, write_checkpoint
from .stage import HALO_ARRAYS, HISTORY_FIELDS, NLIST_ARRAYS, Stage
from .state import State

log = logging.getLogger("packing")

#: The partition's arrays (the same on every rank).
PARTITION_ARRAYS = ("axis", "cut", "left", "right", "lo", "hi")


def config_fingerprint(cfg: PackingConfig) -> str:
    """SHA-256 of the resolved config, without ``checkpoint_every`` (how often checkpoints
    are written does not change the result) and ``accept_unconverged`` (whether the result
    is accepted: a run refused as unconverged resumes from its last checkpoint, at once
    finished, when this is set afterwards)."""
    resolved = cfg.to_dict()
    resolved.pop("checkpoint_every")
    resolved.pop("accept_unconverged")
    return hashlib.sha256(json.dumps(resolved, sort_keys=True).encode()).hexdigest()


def save(run) -> None:
    """Write the checkpoint of ``run`` (the engine's protocol run) to its ``checkpoint`` path
    (atomically, on rank 0; collective): the packing so far plus ``/checkpoint``. Per-rank
    arrays (the state in rank order, and mid-stage each rank's list and halo) are stored
    concatenated, with their rows per rank under ``ranks/``."""
    arrays = {}
    per_rank = {f"state/{k}": v for k, v in run.state.arrays().items()}
    if run.runner is not None:
        per_rank.update({f"local/{k}": v for k, v in run.runner.local_arrays().items()})
        if run.runner.snapshot is not None:
            per_rank.update({f"densest/{k}": v
                             for k, v in run.runner.snapshot.arrays().items()})
    for name, values in per_rank.items():
        arrays[name], arrays[f"ranks/{name}"] = communication.gather_rows(run.comm, values)
    if not run.is_root:
        return
    history = dict(run.history)
    meta = {"fingerprint": config_fingerprint(run.cfg),
            "rng": run.rng.bit_generator.state, "stage_index": run.stage_index,
            "steps": run.steps, "skin": run.skin, "stages": run.stages,
            "inserted": run.inserted, "runner": None, "ranks": run.comm.Get_size()}
    arrays.update({f"reservoir/{k}": v for k, v in run.reservoir.arrays().items()})
    arrays["box"] = run.box
    if run.runner is not None:
        counters = run.runner.counters()
        history[run.runner.stage.name] = {k: np.asarray(v)
                                          for k, v in counters.pop("history").items()}
        meta["runner"] = counters
        arrays.update({f"partition/{k}": getattr(run.runner.partition, k)
                       for k in PARTITION_ARRAYS})
    state = State(**{k: arrays[f"state/{k}"] for k in run.state.arrays()})
    write_checkpoint(run.packing(state, history), arrays, meta, run.checkpoint)
    log.info("checkpoint %s: stage %d, step %d", run.checkpoint, run.stage_index,
             run.steps + (run.runner.step if run.runner else 0))


def load(path, cfg: PackingConfig, n_ranks: int):
    """The checkpoint ``path`` as (packing so far, arrays, meta), checked against the config
    ``cfg`` and, mid-stage, the number of ranks ``n_ranks``."""
    saved, arrays, meta = read_checkpoint(path)
    missing = [f.name for f in dataclasses.fields(State) if f"state/{f.name}" not in arrays]
    if missing:
        raise InputFileError(path, "written by an older version of the packer: it lacks the "
                                   f"per-sphere {', '.join(missing)}; start afresh without "
                                   "--resume (the spheres it holds still read as a packing)")
    missing = [name for name in Stage.COUNTERS if name not in (meta["runner"] or Stage.COUNTERS)]
    if missing:
        raise InputFileError(path, "written in the middle of a stage by an older version of "
                                   f"the packer: it lacks the stage's {', '.join(missing)}; "
                                   "start afresh without --resume (the spheres it holds "
                                   "still read as a packing)")
    fingerprint = config_fingerprint(cfg)
    if meta.get("fingerprint") != fingerprint:
        raise InputFileError(path, f"checkpoint of a different config (fingerprint "
                                   f"{str(meta.get('fingerprint'))[:12]}…, this config "
                                   f"{fingerprint[:12]}…); resume with the config that "
                                   "wrote it, or start afresh without --resume")
    ranks = meta.get("ranks", 1)
    if meta["runner"] is not None and ranks != n_ranks:
        raise InputFileError(path, f"written in the middle of a stage by {ranks} MPI "
                                   f"ranks; resume it with {ranks} ranks (a stage-end "
                                   "checkpoint resumes on any number)")
    return saved, arrays, meta


def resume(run, path) -> None:
    """Put the state saved in the checkpoint ``path`` into ``run`` (the engine's protocol run,
    set up for the same config) so that it goes on from there (collective; rank 0 reads it
    and hands every rank its spheres, and mid-stage its list and halo).

    Raises
    ------
    pipeline_common.InputFileError
        If the file is missing, not a packing checkpoint, written for another config,
        or written mid-stage by another number of ranks.
    """
    comm, loaded, error = run.comm, None, None
    if run.is_root:
        try:
            loaded = load(path, run.cfg, comm.Get_size())
        except InputFileError as exc:
            error = exc
    communication.raise_everywhere(comm, error)
    saved, arrays, meta = loaded if run.is_root else (None, {}, None)
    meta = comm.bcast(meta, root=0)
    names = [s.name for s in run.cfg.protocol]
    histories = comm.bcast(saved.history if run.is_root else None, root=0)

    def rows_per_rank(name):
        if meta["runner"] is None:  # a stage end: every sphere is on rank 0
            return np.array([arrays[name].shape[0] if run.is_root else 0]
                            + [0] * (comm.Get_size() - 1))
        return comm.bcast(arrays[f"ranks/{name}"] if run.is_root else None, root=0)

    def scatter(name):
        return communication.scatter_rows(comm, arrays.get(name), rows_per_rank(name))

    run.state = State(**{k: scatter(f"state/{k}") for k in run.state.arrays()})
    if run.is_root:
        run.reservoir = State(**{k: arrays[f"reservoir/{k}"]
                                 for k in run.reservoir.arrays()})
        run.rng.bit_generator.state = meta["rng"]
    run.box = comm.bcast(arrays.get("box"), root=0)
    run.stage_index, run.steps, run.skin = meta["stage_index"], meta["steps"], meta["skin"]
    run.stages, run.inserted = meta["stages"], meta["inserted"]
    run.history = {name: {q: histories[name][q] for q in HISTORY_FIELDS}
                   for name in names[:run.stage_index]}
    if meta["runner"] is not None:
        counters = dict(meta["runner"])
        partial = histories[names[run.stage_index]]
        counters["history"] = {q: partial[q].tolist() for q in HISTORY_FIELDS}
        run.resume_counters = counters
        local_names = [f"nlist/{k}" for k in NLIST_ARRAYS] + \
            [f"halo/{k}" for k in HALO_ARRAYS] + ["n_levels"]
        run.resume_local = {k: scatter(f"local/{k}") for k in local_names}
        run.resume_partition = {k: comm.bcast(arrays.get(f"partition/{k}"), root=0)
                                for k in PARTITION_ARRAYS}
        if counters["densest_fraction"] is not None:
            run.resume_local["densest"] = State(**{
                k: scatter(f"densest/{k}") for k in run.state.arrays()})
    log.info("resumed from %s: stage %d, step %d", path, run.stage_index,
             run.steps + (meta["runner"] or {}).get("step", 0))
