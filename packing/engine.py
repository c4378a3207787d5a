"""The force-field packer: a whole protocol run (the stage loop, insertion, the result).

:func:`run` is the public entry point (re-exported as ``packing.run``). The modules beside
it: :mod:`packing.state` (the per-sphere state and its initial draw), :mod:`packing.stage`
(one stage: damped dynamics, aids, compaction, termination, history) and
:mod:`packing.checkpoint` (write, read, resume); the per-step work is numba kernels
(:func:`packing._kernels.forces`, :func:`packing._kernels_stage.add_gravity` and
:func:`packing._kernels.kick_drift`) over Verlet lists from :mod:`packing.neighbours`.

Every run goes through the MPI domain layer (:mod:`packing.partition`, :mod:`packing.halo`,
:mod:`packing.communication`; with ``MPI.COMM_SELF`` when no communicator is given): each
rank integrates the spheres it owns, with ghost copies of its neighbours' spheres
refreshed every step; every decision (rebuilds, termination, compaction) comes from
global reductions, so all ranks take the same steps. Between stages, and for checkpoints
and the output, the spheres are gathered on rank 0, which alone inserts, writes and
returns the packing.
"""
from __future__ import annotations

import logging
import time

import numpy as np

from pipeline_common import (
    ConfigError,
    deferred_interrupts,
    interrupt_pending,
    raise_if_interrupted,
)

from . import checkpoint as checkpoints
from . import communication, insertion
from .config import PackingConfig, check_attraction_within_skin, check_box, load
from .io import Packing
from .stage import Stage, diagnosis
from .state import State, initial_state, resolve_skin, size_report, solid_fraction, volume_warnings

__all__ = ["run", "State", "diagnosis", "initial_state", "size_report", "solid_fraction",
           "volume_warnings"]

log = logging.getLogger("packing")

#: Under MPI the ranks agree on a pending SIGINT/SIGTERM (one allreduce) every this many steps.
INTERRUPT_POLL_EVERY = 10


class _Run:
    """A whole protocol: the stage loop, insertion, checkpoints and the result.

    Every rank draws the same initial state; rank 0 keeps it (and the reservoir of spheres
    to insert), the others start empty and receive their spheres at the first list build.
    Between stages the spheres are gathered on rank 0, which inserts the next stage's
    batches and writes checkpoints and the output.
    """

    def __init__(self, cfg: PackingConfig, comm, checkpoint, progress_stream, log_interval,
                 observe=None):
        self.cfg, self.comm, self.checkpoint, self.observe = cfg, comm, checkpoint, observe
        self.is_root = comm.Get_rank() == 0
        self.progress_stream, self.log_interval = progress_stream, log_interval
        self.rng = np.random.default_rng(cfg.seed)
        self.state, self.reservoir = initial_state(cfg, self.rng)
        everything = np.concatenate([self.state.r, self.reservoir.r])
        self.skin = resolve_skin(cfg, everything)
        if cfg.neighbour.skin is None:
            check_attraction_within_skin(cfg, self.skin, derived=True)
        self.box = np.asarray(cfg.box, dtype=float)
        check_box(self.box, cfg.periodic, float(everything.max()), self.skin)
        if not self.is_root:
            self.state, self.reservoir = self.state.take(slice(0)), self.reservoir.take(slice(0))
        self.history, self.stages, self.steps, self.stage_index = {}, [], 0, 0
        self.runner = None
        self.inserted = {}  # counts per type inserted at the start of the current stage
        self.resume_counters = self.resume_local = self.resume_partition = None

    # ----------------------------------------------------------------- stages
    def insert(self, index: int) -> dict:
        """Place the stage's insert batches into the pore space (on rank 0, where the
        spheres are gathered between stages); return counts per type (collective: an
        error is raised on every rank)."""
        stage, cfg = self.cfg.protocol[index], self.cfg
        error = None
        if self.is_root:
            try:
                self.insert_batches(index)
            except ConfigError as exc:
                error = exc
        communication.raise_everywhere(self.comm, error)
        return {cfg.type_names[batch.type]: batch.count for batch in stage.insert}

    def insert_batches(self, index: int) -> None:
        stage, cfg = self.cfg.protocol[index], self.cfg
        for batch in stage.insert:
            of_type = np.flatnonzero(self.reservoir.typ == batch.type)[:batch.count]
            newcomers = self.reservoir.take(of_type)
            self.reservoir = self.reservoir.take(np.setdiff1d(
                np.arange(self.reservoir.r.size), of_type))
            newcomers.permute(np.argsort(-newcomers.r, kind="stable"))  # largest first
            tolerance = stage.sigma_max[batch.type] if batch.tolerance is None \
                else batch.tolerance
            newcomers.x = insertion.place(
                self.state.x, self.state.r, newcomers.r, self.box, cfg.periodic,
                np.full(batch.count, tolerance), batch.attempts, self.rng,
                f"packing.protocol[{index}].insert.{cfg.type_names[batch.type]}.count",
                cfg.neighbour.grid, cfg.neighbour.level_ratio, batch.region)
            self.state.extend(newcomers)
            log.info("stage %s: inserted %d %s", stage.name, batch.count,
                     cfg.type_names[batch.type])

    def gathered(self) -> State | None:
        """Every rank's spheres on rank 0, in rank order (``None`` elsewhere; collective)."""
        rows = {k: communication.gather_rows(self.comm, v)[0]
                for k, v in self.state.arrays().items()}
        return State(**rows) if self.is_root else None

    def execute(self) -> Packing | None:
        t0 = time.perf_counter()
        while self.stage_index < len(self.cfg.protocol):
            index = self.stage_index
            resumed = self.resume_counters is not None
            if not resumed:
                self.inserted = self.insert(index)
            runner = Stage(self.cfg, index, self.state, self.box, self.skin, self.comm,
                           self.progress_stream, self.log_interval, self.on_step)
            if resumed:
                runner.restore(self.resume_counters, self.resume_local, self.resume_partition)
                self.resume_counters = self.resume_local = self.resume_partition = None
            self.runner = runner
            taken, reason = runner.run(self.steps, resumed=resumed)
            self.runner = None
            self.steps += taken
            self.history[runner.stage.name] = {k: np.asarray(v)
                                               for k, v in runner.history.items()}
            record = {
                "name": runner.stage.name, "steps": taken, "termination": reason,
                "dt": runner.dt, "damping": runner.damping, "displacement_cap": runner.cap,
                "attraction_range": runner.attraction, "rebuilds": runner.rebuilds,
                "radius_aid_steps": runner.aid_steps, "grid_levels": runner.grid_levels(),
                "converged_fraction": runner.n_converged / runner.n_total,
                "inserted": self.inserted, "box": self.box.tolist(),
                "solid_fraction": runner.solid_fraction(),
                "compaction_reached": None if runner.compaction is None else (
                    runner.densest_fraction if runner.densest else runner.compacted)}
            if runner.densest:
                record["densest"] = {"solid_fraction": runner.densest_fraction,
                                     "step": runner.densest_step, "failed": runner.failure}
            if runner.n_converged < runner.n_total:
                record["diagnosis"] = runner.diagnose()[1]
            self.stages.append(record)
            gathered = self.gathered()
            self.state = gathered if self.is_root else self.state.take(slice(0))
            if self.is_root:
                self.stages[-1]["size_report"] = size_report(self.cfg, gathered)
            self.stage_index += 1
            if self.checkpoint is not None:
                checkpoints.save(self)
        log.info("packed %d spheres in %d steps, %.1f s", self.state.r.size, self.steps,
                 time.perf_counter() - t0)
        return self.result() if self.is_root else None

    def on_step(self, runner: Stage) -> None:
        if self.observe is not None:
            self.observe(runner)
        every, step = self.cfg.checkpoint_every, self.steps + runner.step
        due = self.checkpoint is not None and every and step % every == 0
        if due:
            checkpoints.save(self)
        if (self.comm.Get_size() == 1 or step % INTERRUPT_POLL_EVERY == 0) and \
                interrupt_pending(self.comm):  # SIGINT/SIGTERM: a last checkpoint, then end
            if self.checkpoint is not None and not due:
                checkpoints.save(self)
            raise_if_interrupted()

    # ----------------------------------------------------------------- output
    def packing(self, state: State, history, run_record=None) -> Packing:
        """The spheres of ``state`` (all of them, on rank 0), in creation order, as a
        :class:`Packing`."""
        s, cfg = state, self.cfg
        stage = cfg.protocol[min(self.stage_index, len(cfg.protocol) - 1)]
        order = s.creation_order()
        resolved = cfg.to_dict()
        if run_record is not None:
            resolved["run"] = run_record
        return Packing(center=s.x[order], radius=s.r[order], type=s.typ[order],
                       box=self.box.copy(), periodic=cfg.periodic, type_names=cfg.type_names,
                       sigma_max=np.array(stage.sigma_max), k=np.array(stage.k),
                       seed=cfg.seed, converged=bool(np.all(s.converged)),
                       steps=self.steps + (self.runner.step if self.runner else 0),
                       config=resolved, history=history)

    def result(self) -> Packing:
        s, last = self.state, self.cfg.protocol[-1]
        report = size_report(self.cfg, s)
        return self.packing(s, self.history, {
            "skin": self.skin, "n": int(s.r.size), "stages": self.stages,
            "rattlers": int(np.count_nonzero(s.max_sigma <= -last.params.contact_tolerance)),
            "max_overlap": float(np.max(s.max_sigma, initial=0.0)),
            "solid_fraction": solid_fraction(s.r, self.box), "box": self.box.tolist(),
            "unconverged": {name: int(np.count_nonzero(~s.converged & (s.typ == t)))
                            for t, name in enumerate(self.cfg.type_names)},
            "size_report": report, "warnings": volume_warnings(report),
            "diagnosis": self.stages[-1].get("diagnosis")})


def run(config, comm=None, *, checkpoint=None, resume=None, progress_stream=None,
        log_interval: float = 5.0, observe=None) -> Packing | None:
    """Build a sphere packing from a packing config.

    Parameters
    ----------
    config : str, os.PathLike, mapping or PackingConfig
        A config file (a whole study or its packing section), a mapping, or a validated
        :class:`packing.config.PackingConfig`.
    comm : mpi4py communicator, optional
        Run domain-decomposed over its ranks (collective: every rank calls ``run`` with
        the same arguments); ``None``: one rank (``MPI.COMM_SELF``). The same seed and
        rank count give an identical packing; other rank counts give a statistically
        equivalent one (docs/packing_mpi.md).
    checkpoint : str or os.PathLike, optional
        Write a checkpoint here (from rank 0) at each stage end and every
        ``checkpoint_every`` steps.
    resume : str or os.PathLike, optional
        Continue from this checkpoint (written for the same config, and mid-stage with
        the same number of ranks); the result is identical to the uninterrupted run's.
    progress_stream : file-like, optional
        Where progress lines go on rank 0 (``None``: only the ``packing`` logger).
    log_interval : float
        Seconds between progress lines.
    observe : callable, optional
        Called on every rank after every step with the running :class:`packing.stage.Stage`
        (its ``state``, ``step``, ``box``, ``skin``, ``rebuilds``), to watch a run without
        changing it (benchmarks, monitoring); it must not modify the stage.

    Returns
    -------
    packing.io.Packing or None
        On rank 0: centres, radii, types, convergence state and per-stage history;
        ``config`` holds the resolved config plus a ``run`` record (derived dt, damping,
        skin, stage outcomes, final box, size report). Wall time goes to the log only, so
        that the same seed gives an identical file. ``None`` on the other ranks.

    Raises
    ------
    pipeline_common.ConfigError
        For an invalid config (before any work starts), or insert batches the pore space
        cannot take, or a compaction target the box cannot reach (on every rank).
    pipeline_common.InputFileError
        If ``resume`` is missing, not a checkpoint, from a different config, or written
        mid-stage by another number of ranks (on every rank).
    """
    if comm is None:
        from mpi4py import MPI
        comm = MPI.COMM_SELF
    protocol = _Run(load(config), comm, checkpoint, progress_stream, log_interval, observe)
    if resume is not None:
        checkpoints.resume(protocol, resume)
    with deferred_interrupts():  # a signal ends the run after a step, with a checkpoint
        packed = protocol.execute()
        if interrupt_pending(comm):  # a signal after the last step: the last checkpoint is
            raise_if_interrupted()   # written, resuming from it gives the result at once
    return packed
