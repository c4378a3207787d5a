"""MPI communication of the domain decomposition: sphere migration, the global reductions
of a step, and gathering or scattering per-sphere rows on one rank. Buffer-based (numpy
arrays, no pickles); mpi4py is imported only when a function is called."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pipeline_common import ConfigError, InputFileError

from . import neighbours


def _alltoallv(comm, send: np.ndarray, send_counts: np.ndarray, recv_counts: np.ndarray,
               out: np.ndarray | None = None) -> np.ndarray:
    """Rows of ``send`` (grouped by destination, ``send_counts`` per rank) to every rank;
    returns the received rows grouped by source (into ``out`` if given)."""
    from mpi4py.util.dtlib import from_numpy_dtype
    send = np.ascontiguousarray(send)
    row = int(np.prod(send.shape[1:], dtype=np.int64))
    if out is None:
        out = np.empty((int(recv_counts.sum()),) + send.shape[1:], dtype=send.dtype)
    datatype = from_numpy_dtype(send.dtype)
    sc, rc = send_counts * row, recv_counts * row
    sd = np.concatenate([[0], np.cumsum(sc)[:-1]])
    rd = np.concatenate([[0], np.cumsum(rc)[:-1]])
    comm.Alltoallv([send, (sc, sd), datatype], [out, (rc, rd), datatype])
    return out


def _exchange_counts(comm, send_counts: np.ndarray) -> np.ndarray:
    recv_counts = np.empty_like(send_counts)
    comm.Alltoall(send_counts, recv_counts)
    return recv_counts


def migrate(comm, destination: np.ndarray, arrays: Mapping[str, np.ndarray],
            order_by: str | None = "ids") -> dict:
    """Send every sphere to rank ``destination[i]``, all its per-sphere arrays together.

    Parameters
    ----------
    comm : mpi4py communicator
    destination : ndarray (n_local,) int
        New owner of each local sphere, e.g. ``partition.owner(x)``.
    arrays : mapping name -> ndarray (n_local, ...)
        The per-sphere state (positions, velocities, radii, flags, ids, ...); any dtype.
    order_by : str or None
        Name of an array to sort the received spheres by (the global ``ids``), so that the
        local order does not depend on where a sphere came from; ``None`` keeps the
        arrival order (by source rank, then source order).

    Returns
    -------
    dict name -> ndarray (n_new, ...)
        With ``order_by=None`` and no sphere changing rank anywhere, ``arrays`` itself
        (nothing to send; one ``Allreduce`` decides it).
    """
    from mpi4py import MPI
    destination = np.asarray(destination, dtype=np.int64)
    if order_by is None:
        leaving = np.array([np.count_nonzero(destination != comm.Get_rank())], dtype=np.int64)
        comm.Allreduce(MPI.IN_PLACE, leaving, op=MPI.SUM)
        if leaving[0] == 0:
            return dict(arrays)
    order = np.argsort(destination, kind="stable")
    send_counts = np.bincount(destination, minlength=comm.Get_size()).astype(np.int64)
    recv_counts = _exchange_counts(comm, send_counts)
    out = {name: _alltoallv(comm, np.asarray(values)[order], send_counts, recv_counts)
           for name, values in arrays.items()}
    if order_by is not None:
        canonical = np.argsort(out[order_by], kind="stable")
        out = {name: np.ascontiguousarray(values[canonical]) for name, values in out.items()}
    return out


@dataclass(frozen=True)
class StepTotals:
    """Global values of one step, over the owned spheres of every rank."""

    n_converged: int
    n_spheres: int
    max_overlap: float
    kinetic_energy: float
    max_shift: float


def step_totals(comm, converged: np.ndarray, max_sigma: np.ndarray, kinetic: float,
                max_shift: float) -> StepTotals:
    """Converged count, sphere count, max overlap (max σ, at least 0), kinetic energy and
    largest displacement since the build, from this rank's owned spheres (collective:
    one ``Allreduce`` for the sums and one for the maxima)."""
    from mpi4py import MPI
    sums = np.array([np.count_nonzero(converged), converged.size, kinetic], dtype=float)
    maxima = np.array([np.max(max_sigma, initial=0.0), max_shift], dtype=float)
    comm.Allreduce(MPI.IN_PLACE, sums, op=MPI.SUM)
    comm.Allreduce(MPI.IN_PLACE, maxima, op=MPI.MAX)
    return StepTotals(n_converged=int(sums[0]), n_spheres=int(sums[1]),
                      max_overlap=float(maxima[0]), kinetic_energy=float(sums[2]),
                      max_shift=float(maxima[1]))


def needs_rebuild(comm, nlist: neighbours.NeighbourList, n_owned: int, shift,
                  radius: np.ndarray | None = None, scale: float = 1.0) -> bool:
    """:meth:`NeighbourList.needs_rebuild` over all ranks: the two largest closure bounds
    (:meth:`NeighbourList.closure_bounds` of the owned spheres: displacement ``shift``,
    radius growth, share of the box shrink ``scale``) of any spheres anywhere against the
    skin (collective: one ``Allgather`` of two values per rank)."""
    mine = np.array(nlist.closure_bounds(n_owned, shift, radius, scale))
    every = np.empty(2 * comm.Get_size())
    comm.Allgather(mine, every)
    every.sort()
    return bool(every[-1] + every[-2] > nlist.skin)


def total(comm, *values) -> np.ndarray:
    """The sums over all ranks of ``values`` (floats; one ``Allreduce``)."""
    from mpi4py import MPI
    out = np.array(values, dtype=float)
    comm.Allreduce(MPI.IN_PLACE, out, op=MPI.SUM)
    return out


def largest(comm, *values) -> np.ndarray:
    """The maxima over all ranks of ``values`` (floats; one ``Allreduce``)."""
    from mpi4py import MPI
    out = np.array(values, dtype=float)
    comm.Allreduce(MPI.IN_PLACE, out, op=MPI.MAX)
    return out


# --------------------------------------------------------------------------- gather, scatter
def gather_rows(comm, values: np.ndarray, root: int = 0):
    """Every rank's rows of ``values`` concatenated in rank order on ``root`` (collective).

    Returns
    -------
    (ndarray or None, ndarray (R,) int64)
        The rows (``None`` on the other ranks) and the rows per rank (on every rank).
    """
    from mpi4py.util.dtlib import from_numpy_dtype
    values = np.ascontiguousarray(values)
    counts = np.empty(comm.Get_size(), dtype=np.int64)
    comm.Allgather(np.array([values.shape[0]], dtype=np.int64), counts)
    datatype = from_numpy_dtype(values.dtype)
    row = int(np.prod(values.shape[1:], dtype=np.int64))
    out, receive = None, None
    if comm.Get_rank() == root:
        out = np.empty((int(counts.sum()),) + values.shape[1:], dtype=values.dtype)
        displs = np.concatenate([[0], np.cumsum(counts * row)[:-1]])
        receive = [out, (counts * row, displs), datatype]
    comm.Gatherv([values, datatype], receive, root=root)
    return out, counts


def scatter_rows(comm, values: np.ndarray | None, counts, root: int = 0) -> np.ndarray:
    """The inverse of :func:`gather_rows`: rank b gets rows ``counts[:b].sum()`` up to
    ``counts[:b + 1].sum()`` of ``values`` (given on ``root`` only; collective)."""
    from mpi4py.util.dtlib import from_numpy_dtype
    layout = (values.dtype.str, values.shape[1:]) if comm.Get_rank() == root else None
    dtype, trailing = comm.bcast(layout, root=root)
    counts = np.asarray(counts, dtype=np.int64)
    datatype = from_numpy_dtype(np.dtype(dtype))
    row = int(np.prod(trailing, dtype=np.int64))
    out = np.empty((int(counts[comm.Get_rank()]),) + tuple(trailing), dtype=dtype)
    send = None
    if comm.Get_rank() == root:
        displs = np.concatenate([[0], np.cumsum(counts * row)[:-1]])
        send = [np.ascontiguousarray(values), (counts * row, displs), datatype]
    comm.Scatterv(send, [out, datatype], root=root)
    return out


def raise_everywhere(comm, error: Exception | None) -> None:
    """Raise on every rank the :class:`ConfigError` or :class:`InputFileError` that rank 0
    met (``error``; ``None`` there: nothing to raise). Collective."""
    fields = None
    if isinstance(error, ConfigError):
        fields = (ConfigError, (error.key, error.value, error.allowed))
    elif isinstance(error, InputFileError):
        fields = (InputFileError, (error.path, error.problem))
    fields = comm.bcast(fields, root=0)
    if error is not None:
        raise error
    if fields is not None:
        kind, args = fields
        raise kind(*args)
