"""Checkpoints within a blockwise measure: a killed measure resumes after its saved blocks.

A blockwise measure (:mod:`analysis.blockwise`) makes one or more passes over the blocks of
the image, and each pass accumulates a small state that does not depend on the order of
the blocks: integer sums (voxel counts, the 2x2x2 configuration histogram, label pair
counts, S2 pair counts) and tables of value -> count (the PSD's distances and local
thicknesses). :class:`MeasureCheckpoint` saves that state, with the number of blocks of the
pass done, every ``analysis.checkpoint_seconds`` of wall time (checked after each block), at
the end of every pass, and after the block that was running when a SIGINT/SIGTERM came;
atomically, to ``.<output>.partial/<measure>.blocks.h5`` beside the saved measures
(:mod:`analysis.checkpoint`), under their key (image, config, code). A rerun starts each
pass after its saved blocks, from the saved state; sums of integers and exactly merged
tables make the result bit for bit the uninterrupted one.

Under MPI a pass goes round by round: in the round starting at block k, rank r takes block
k + r, as the uninterrupted run shares them. After each round one reduction tells every rank
whether rank 0's clock says a checkpoint is due and whether any rank got a signal; the
ranks' states are then reduced pairwise onto rank 0 (the combination is exact, so its
order does not matter), which writes. After a resume rank 0 starts from the saved state
and the other ranks from an empty one, so any number of ranks continues any checkpoint.

Checkpoint file (``analysis-blocks/1``): attributes ``format``, ``key``, ``measure``,
``code`` and ``seconds`` (the measure's time so far); one group per pass, ``/passes/<i>``
in order, with attributes ``stage``, ``plan`` (JSON: the blocks), ``done`` and ``blocks``,
and its state in ``state/`` as checksummed datasets (arrays) and JSON attributes (numbers).
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
import time
from pathlib import Path

import h5py
import numpy as np

from pipeline_common import (
    AtomicHDF5,
    CodeVersion,
    ProgressLine,
    checked_dataset,
    code_version,
    deferred_interrupts,
    interrupt_pending,
    raise_if_interrupted,
    read_dataset,
)

BLOCKS_FORMAT = "analysis-blocks/1"

#: Least seconds between two progress lines of a pass over blocks.
PROGRESS_EVERY = 30.0


def blocks_path(folder, measure) -> Path:
    """Where the checkpoint of ``measure``'s blocks is kept in the partial ``folder``."""
    return Path(folder) / f"{measure}.blocks.h5"


def summed(states: list[dict]) -> dict:
    """The ranks' states added key by key (arrays and numbers)."""
    return {name: sum(state[name] for state in states) for name in states[0]}


# ---------------------------------------------------------------------------------------
# The file.
# ---------------------------------------------------------------------------------------
def write_blocks(path, key: str, measure: str, seconds: float, passes) -> None:
    """Write the checkpoint of ``measure``: ``passes``, a list of (stage, plan, done,
    blocks, state), atomically."""
    with AtomicHDF5(path) as f:
        f.attrs["format"] = BLOCKS_FORMAT
        f.attrs["key"] = key
        f.attrs["measure"] = measure
        f.attrs["code"] = json.dumps(dataclasses.asdict(code_version()))
        f.attrs["seconds"] = json.dumps(float(seconds))
        for i, (stage, plan, done, blocks, state) in enumerate(passes):
            group = f.create_group(f"passes/{i}")
            group.attrs["stage"] = stage
            group.attrs["plan"] = json.dumps(plan)
            group.attrs["done"] = int(done)
            group.attrs["blocks"] = int(blocks)
            values = group.create_group("state")
            for name, value in state.items():
                if isinstance(value, np.ndarray):
                    checked_dataset(values, name, value)
                else:
                    values.attrs[name] = json.dumps(value.item() if isinstance(
                        value, np.generic) else value)


def read_blocks(path, key: str, measure: str) -> tuple[dict | None, float, str | None]:
    """The saved passes of ``measure`` as ``{stage: (plan, done, blocks, state)}``, the
    measure's seconds so far, and why they are not used (None: used, or no file)."""
    path = Path(path)
    if not path.exists():
        return None, 0.0, None
    try:
        with h5py.File(path, "r") as f:
            found = (f.attrs.get("format"), f.attrs.get("measure"))
            if found != (BLOCKS_FORMAT, measure):
                return None, 0.0, (f"not a checkpoint of {measure} (format, measure: "
                                   f"{found[0]!r}, {found[1]!r})")
            if f.attrs.get("key") != key:
                return None, 0.0, _other_run(f.attrs.get("code"))
            passes = {}
            for i in range(len(f["passes"])):
                group = f[f"passes/{i}"]
                state = {name: read_dataset(data, path) for name, data in group["state"].items()}
                state.update({name: json.loads(text)
                              for name, text in group["state"].attrs.items()})
                passes[str(group.attrs["stage"])] = (json.loads(group.attrs["plan"]),
                                                     int(group.attrs["done"]),
                                                     int(group.attrs["blocks"]), state)
            return passes, float(json.loads(f.attrs["seconds"])), None
    except (OSError, KeyError, TypeError, ValueError) as exc:  # truncated, damaged
        # (InputFileError is a ValueError), or of another layout
        return None, 0.0, f"it cannot be read ({exc})"


def _other_run(code) -> str:
    """Why a checkpoint of another key is not used, from its ``code`` attribute."""
    current = dataclasses.asdict(code_version())
    try:
        saved = json.loads(code)
    except (TypeError, ValueError):
        saved = None
    if saved == current:
        return "it was made for another image or config"
    try:
        made_by = CodeVersion(**saved).describe()
    except TypeError:
        made_by = "unrecorded"
    return f"it was made by other code ({made_by}; this run: {code_version().describe()})"


# ---------------------------------------------------------------------------------------
# One measure's checkpoints, and its passes over the blocks.
# ---------------------------------------------------------------------------------------
class MeasureCheckpoint:
    """The checkpoints of one blockwise measure; rank 0 reads and writes them and
    broadcasts what it read.

    Parameters
    ----------
    path : path or None
        The checkpoint file (:func:`blocks_path`); None: no checkpoints (the passes only
        share the blocks between the ranks).
    key : str
        What the checkpoint must match (:func:`analysis.checkpoint.run_key`).
    measure : str
    interval : float
        Seconds of wall time between checkpoints (0: after every block, or round of blocks
        under MPI).
    comm : mpi4py communicator, optional
    progress : file-like or None
        Where a resume, a checkpoint that is not used, and each pass's progress over its
        blocks (at most every :data:`PROGRESS_EVERY` s, with an ETA) are said (rank 0).
    fresh : bool
        Ignore a saved checkpoint (the first one written replaces it).
    """

    def __init__(self, path, key, measure, interval=0.0, comm=None, progress=sys.stderr,
                 fresh=False):
        self.path = None if path is None else Path(path)
        self.key, self.measure, self.interval = key, measure, interval
        self.comm, self.progress = comm, progress
        self.writer = comm is None or comm.rank == 0
        self.start = time.perf_counter()
        self.finished: list[tuple] = []         # (stage, plan, blocks, blocks, total)
        self.resumed = 0                        # blocks not computed again
        saved, earlier = None, 0.0
        if self.path is not None and self.writer and not fresh:
            saved, earlier, why = read_blocks(self.path, key, measure)
            if why is not None:
                self.say(f"the checkpoint {self.path.name} is not used: {why}; computing "
                         f"{measure} from its first block")
        if comm is not None and self.path is not None:
            saved, earlier = comm.bcast((saved, earlier), root=0)
        self.saved, self.earlier = saved or {}, earlier

    @classmethod
    def none(cls, measure, comm=None, progress=None) -> MeasureCheckpoint:
        """No checkpoints: the passes only share the blocks between the ranks (and report
        their progress on ``progress``)."""
        return cls(None, None, measure, comm=comm, progress=progress)

    @property
    def enabled(self) -> bool:
        """Whether checkpoints are read and written."""
        return self.path is not None

    def seconds(self) -> float:
        """Wall time of the measure so far: this run's, and that of the runs whose
        checkpoint it continues (up to their last checkpoint)."""
        return self.earlier + time.perf_counter() - self.start

    def say(self, text) -> None:
        """One line ``analysis: <measure>: text`` on ``progress`` (rank 0)."""
        if self.progress is not None and self.writer:
            print(f"analysis: {self.measure}: {text}", file=self.progress, flush=True)

    def blocks(self, stage, items, plan, state, combine=summed) -> BlockPass:
        """A pass named ``stage`` over ``items`` (blocks, or anything listed in one order on
        every rank), cut as ``plan`` says (JSON-ready), accumulating ``state`` (a dict of
        arrays and numbers, updated by the caller through ``BlockPass.state``);
        ``combine`` makes one state of a list of them."""
        return BlockPass(self, stage, list(items), plan, state, combine)

    def agreed(self, due) -> tuple[bool, bool]:
        """Whether rank 0's ``due`` holds, and whether any rank got SIGINT/SIGTERM (then
        every rank raises it at :func:`raise_if_interrupted`); one reduction under MPI."""
        signal = interrupt_pending()
        if self.comm is None:
            return due, signal is not None
        from mpi4py import MPI

        flags = np.array([signal or 0, due and self.writer], dtype=np.int64)
        self.comm.Allreduce(MPI.IN_PLACE, flags, op=MPI.MAX)
        if flags[0]:
            interrupt_pending(self.comm)         # agreed by all: each rank raises it
        return bool(flags[1]), bool(flags[0])

    def write(self, stage, plan, done, blocks, state) -> None:
        """Save the finished passes and this one (rank 0)."""
        if self.writer:
            write_blocks(self.path, self.key, self.measure, self.seconds(),
                         [*self.finished, (stage, plan, done, blocks, state)])

    def discard(self) -> None:
        """Remove the checkpoint (the measure's result is saved)."""
        if self.enabled and self.writer:
            self.path.unlink(missing_ok=True)


class BlockPass:
    """One pass of a measure over its blocks: a context manager (SIGINT/SIGTERM wait for the
    end of the block, or round, inside it) whose iteration yields this rank's blocks not
    done yet; ``state`` is the accumulated state, ``total`` (after the loop) the state of
    all blocks, on every rank."""

    def __init__(self, owner: MeasureCheckpoint, stage, items, plan, state, combine):
        self.owner, self.stage, self.items, self.combine = owner, stage, items, combine
        self.plan = json.loads(json.dumps({**plan, "blocks": len(items)}))
        self.state, self.done, self.total = state, 0, None
        self._stack = contextlib.ExitStack()
        saved = owner.saved.get(stage)
        if saved is None:
            return
        saved_plan, done, _, saved_state = saved
        if saved_plan != self.plan:              # and the later passes built on it
            owner.say(f"the checkpoint of its {stage} pass is not used: it was cut as "
                      f"{saved_plan}, this run as {self.plan}; the pass starts from its "
                      "first block")
            owner.saved = {}
            return
        self.done = done
        owner.resumed += done
        if owner.writer:
            self.state = saved_state
        if done:
            owner.say(f"resuming its {stage} pass after {done} of {len(items)} blocks "
                      "(from the checkpoint)")

    def __enter__(self) -> BlockPass:
        if self.owner.enabled:
            self._stack.enter_context(deferred_interrupts())
        return self

    def __exit__(self, *exc):
        return self._stack.__exit__(*exc)

    def _combined(self, everywhere):
        """The state of all ranks' blocks: on every rank, or on rank 0 only (None on the
        others); reduced pairwise, so no rank holds more than two states at once."""
        comm = self.owner.comm
        if comm is None:
            return self.combine([self.state])
        from mpi4py import MPI

        op = MPI.Op.Create(lambda a, b, _: self.combine([a, b]), commute=True)
        try:
            if everywhere:
                return comm.allreduce(self.state, op=op)
            return comm.reduce(self.state, op=op, root=0)
        finally:
            op.Free()

    def __iter__(self):
        owner, comm, n = self.owner, self.owner.comm, len(self.items)
        size, rank = (1, 0) if comm is None else (comm.size, comm.rank)
        last = time.monotonic()
        # blocks of this run: a resumed pass's rate and ETA leave out those it took up
        line = ProgressLine(f"analysis[{owner.measure} {self.stage}]", total=n - self.done,
                            unit="blocks", interval=PROGRESS_EVERY,
                            stream=owner.progress if owner.writer else None)
        resumed_at = self.done
        for first in range(self.done, n, size):
            if first + rank < n:
                yield self.items[first + rank]
            done = min(first + size, n)
            line.update(done - resumed_at, force=done == n, of_pass=f"{done}/{n}")
            if not owner.enabled or done == n:
                continue
            due, signal = owner.agreed(time.monotonic() - last >= owner.interval)
            if due or signal:
                owner.write(self.stage, self.plan, done, n, self._combined(everywhere=False))
                last = time.monotonic()
            if signal:
                raise_if_interrupted()
        self.done = n
        self.total = self._combined(everywhere=True)
        if owner.enabled:
            owner.write(self.stage, self.plan, n, n, self.total)
            owner.finished.append((self.stage, self.plan, n, n, self.total))
            if interrupt_pending(comm):
                raise_if_interrupted()
