"""Distributed checks of packing.domain against the serial kernels; run under MPI:

    mpiexec -n R python -m mpi4py tests/mpi/packing_domain_checks.py OUT.json [--fail-rank K]

Every rank builds the same random inputs from a seed; rank 0 also runs the serial reference
and writes the measured differences to OUT.json (the pytest side asserts on them). With
``--fail-rank K`` rank K raises in the middle of a halo update, to show that the job aborts.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from packing import _kernels, domain, neighbours
from tests.mpi import naive

COMM = MPI.COMM_WORLD
RANK, SIZE = COMM.Get_rank(), COMM.Get_size()


def scatter(n, how):
    """The indices this rank starts with: an arbitrary distribution ('strided' or 'blocks')."""
    if how == "strided":
        return np.arange(RANK, n, SIZE)
    return np.array_split(np.arange(n), SIZE)[RANK]


def gather_by_id(ids, *arrays):
    """Rank 0: the arrays of every rank, arranged by global id (None elsewhere)."""
    parts = COMM.gather((ids,) + arrays, root=0)
    if RANK != 0:
        return None
    all_ids = np.concatenate([p[0] for p in parts])
    out = [all_ids]
    for k in range(len(arrays)):
        values = np.concatenate([p[k + 1] for p in parts])
        arranged = np.empty_like(values)
        arranged[all_ids] = values
        out.append(arranged)
    return out


def serial_forces(x, r, typ, box, periodic, nlist):
    n = x.shape[0]
    f, max_sigma, own_sigma = np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    converged, force_free = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    n_conv, max_overlap = _kernels.forces(
        x, r, typ, naive.SIGMA_MAX, naive.STIFFNESS, naive.REQUIRE_CONTACT, nlist.start,
        nlist.nbr, box, periodic, 0, naive.ATTRACTION, naive.CONTACT_TOLERANCE, naive.PUSH, f,
        max_sigma, own_sigma, converged, force_free)
    return f, max_sigma, converged, force_free, n_conv, max_overlap


def distribute(x, r, typ, box, how, extra=None):
    """Balance by count, migrate; returns (partition, owned arrays)."""
    start = scatter(r.size, how)
    arrays = {"x": x[start], "r": r[start], "typ": typ[start], "ids": start.astype(np.int64)}
    arrays.update({k: v[start] for k, v in (extra or {}).items()})
    partition = domain.balance(COMM, arrays["x"], np.ones(start.size), box)
    return partition, domain.migrate(COMM, partition.owner(arrays["x"]), arrays)


def check_forces(periodic, report):
    x, r, typ, box, periodic = naive.polydisperse(7, periodic)
    partition, owned = distribute(x, r, typ, box, "strided")
    local = domain.localize(COMM, partition, owned["x"], owned["r"], owned["typ"], box, periodic,
                            naive.SKIN)
    thick = domain.select_ghosts(COMM, owned["x"], owned["r"], partition, box, periodic,
                                 naive.SKIN, cells=1, singles=0)
    f, max_sigma, converged, force_free, _, _ = serial_forces(local.x, local.r, local.typ, box,
                                                              periodic, local.nlist)
    n = local.n_owned
    totals = domain.step_totals(COMM, converged[:n], max_sigma[:n], 0.0, 0.0)
    # brute-force ghost reference, per rank, on that rank
    owner = partition.owner(x)
    required = naive.required_ghosts(x, r, owner, RANK, box, periodic, naive.SKIN)
    ghost_ids = local.halo.extend(owned["ids"])[n:]
    missing = np.setdiff1d(required, ghost_ids).size
    counts = np.array([n, local.halo.n_ghosts, thick.n_ghosts, missing,
                       int(np.all(owner[owned["ids"]] == RANK)),
                       int(np.all(owner[ghost_ids] != RANK)),
                       int(np.unique(ghost_ids).size == ghost_ids.size),
                       int(np.all(naive.in_sub_box(owned["x"], partition.lo[RANK],
                                                   partition.hi[RANK]))),
                       required.size], dtype=np.int64)
    per_rank = np.empty((SIZE, counts.size), dtype=np.int64)
    COMM.Gather(counts, per_rank, root=0)
    gathered = gather_by_id(owned["ids"], f[:n], max_sigma[:n], converged[:n], force_free[:n])
    if RANK != 0:
        return
    ids, f_d, sig_d, conv_d, free_d = gathered
    ref = serial_forces(x, r, typ, box, periodic,
                        neighbours.build(x, r, box, periodic, naive.SKIN))
    f_s, sig_s, conv_s, free_s, n_conv, max_overlap = ref
    key = "periodic" if periodic.all() else "wall_z"
    report[key] = {
        "n": int(r.size), "radius_ratio": float(r.max() / r.min()),
        "ids_exact": bool(np.array_equal(np.sort(ids), np.arange(r.size))),
        "force_rel_error": float(np.max(np.abs(f_d - f_s)) / np.max(np.abs(f_s))),
        "max_sigma_equal": bool(np.array_equal(sig_d, sig_s)),
        "converged_equal": bool(np.array_equal(conv_d, conv_s)),
        "force_free_equal": bool(np.array_equal(free_d, free_s)),
        "n_converged": [totals.n_converged, int(n_conv)],
        "max_overlap": [totals.max_overlap, float(max_overlap)],
        "n_spheres": totals.n_spheres, "touching": int(np.count_nonzero(sig_s > 0)),
        "forced": int(np.count_nonzero(~free_s)),
        "owned": per_rank[:, 0].tolist(), "ghosts": per_rank[:, 1].tolist(),
        "ghosts_largest_sphere_halo": per_rank[:, 2].tolist(),
        "missing_ghosts": per_rank[:, 3].tolist(), "owner_ok": per_rank[:, 4].tolist(),
        "ghosts_foreign": per_rank[:, 5].tolist(), "ghosts_unique": per_rank[:, 6].tolist(),
        "owned_in_sub_box": per_rank[:, 7].tolist(), "required_ghosts": per_rank[:, 8].tolist(),
    }


def check_balance(report):
    """Sedimented input: balance by count, then by the pair count of the local lists."""
    x, r, typ, box, periodic = naive.polydisperse(11, [True, True, False], n_fines=12000,
                                                  box=(36.0, 36.0, 72.0), sediment=True)
    partition, owned = distribute(x, r, typ, box, "blocks")

    def measured(partition, owned):
        local = domain.localize(COMM, partition, owned["x"], owned["r"], owned["typ"], box,
                                periodic, naive.SKIN)
        weight = domain.work(local.nlist, local.n_owned)
        return domain.imbalance(COMM, float(weight.sum())), weight

    by_count, weight = measured(partition, owned)
    partition = domain.balance(COMM, owned["x"], weight, box)
    owned = domain.migrate(COMM, partition.owner(owned["x"]), owned)
    by_work, _ = measured(partition, owned)
    result = {"imbalance_by_count_partition": by_count, "imbalance_by_work_partition": by_work}
    result["sub_box_z"] = [partition.lo[:, 2].tolist(), partition.hi[:, 2].tolist()]
    if RANK == 0:
        report["balance"] = result


def check_migration(report):
    """Every per-sphere array moves with its sphere, twice (to the partition by count, then
    to one by another weight)."""
    x, r, typ, box, periodic = naive.polydisperse(3, [True, True, True], n_fines=3000)
    rng = np.random.default_rng(5)
    state = {"v": rng.normal(size=(r.size, 3)), "frozen": rng.random(r.size) < 0.3,
             "stuck": rng.integers(0, 100, r.size), "search_dir": rng.normal(size=(r.size, 3)),
             "flags": rng.integers(0, 255, r.size).astype(np.uint8)}
    partition, owned = distribute(x, r, typ, box, "strided", extra=state)
    ok = bool(np.all(partition.owner(owned["x"]) == RANK))
    # sub-boxes from a different weight: many spheres change owner
    partition = domain.balance(COMM, owned["x"], 1.0 + owned["stuck"], box)
    moved = domain.migrate(COMM, partition.owner(owned["x"]), owned)
    ok &= bool(np.all(partition.owner(moved["x"]) == RANK))
    names = ["x", "r", "typ", *state]
    gathered = gather_by_id(moved["ids"], *(moved[k] for k in names))
    flags = np.array([ok], dtype=np.int64)
    COMM.Allreduce(MPI.IN_PLACE, flags, op=MPI.MIN)
    if RANK == 0:
        reference = {"x": x, "r": r, "typ": typ, **state}
        report["migration"] = {
            "owner_ok": bool(flags[0]),
            "ids_exact": bool(np.array_equal(np.sort(gathered[0]), np.arange(r.size))),
            "arrays_equal": {k: bool(np.array_equal(v, reference[k]))
                             for k, v in zip(names, gathered[1:])},
            "dtypes_kept": all(moved[k].dtype == reference[k].dtype for k in names)}


def check_empty_ranks(report):
    """All spheres in one corner: the other ranks own nothing and still take part."""
    x, r, typ, box, periodic = naive.polydisperse(9, [True, True, True], n_fines=40,
                                                  n_large=0, box=36.0)
    x *= 0.1
    partition = domain.balance(COMM, np.zeros((0, 3)), np.zeros(0), box)  # no weight: halves
    start = scatter(r.size, "strided")
    owned = domain.migrate(COMM, partition.owner(x[start]),
                           {"x": x[start], "r": r[start], "typ": typ[start], "ids": start})
    local = domain.localize(COMM, partition, owned["x"], owned["r"], owned["typ"], box,
                            periodic, naive.SKIN)
    f = serial_forces(local.x, local.r, local.typ, box, periodic, local.nlist)[0]
    owned_counts = np.array(COMM.allgather(local.n_owned))
    gathered = gather_by_id(owned["ids"], f[:local.n_owned])
    if RANK == 0:
        reference = serial_forces(x, r, typ, box, periodic,
                                  neighbours.build(x, r, box, periodic, naive.SKIN))[0]
        report["empty_ranks"] = {
            "owned": owned_counts.tolist(),
            "force_rel_error": float(np.max(np.abs(gathered[1] - reference))
                                     / np.max(np.abs(reference)))}


def damped_parameters(r):
    inv_mass = 1.0 / r ** 3
    omega = np.sqrt(naive.STIFFNESS.max() * 2.0 * r.min() * inv_mass.max())
    return inv_mass, 0.1 / omega, 0.5 * omega, 0.1 * naive.SKIN


def serial_steps(x, r, typ, box, periodic, steps):
    x = x.copy()
    v = np.zeros_like(x)
    inv_mass, dt, damping, cap = damped_parameters(r)
    moving = np.ones(r.size, np.uint8)
    nlist = neighbours.build(x, r, box, periodic, naive.SKIN)
    rebuilds = 1
    for _ in range(steps):
        f = serial_forces(x, r, typ, box, periodic, nlist)[0]
        shift = np.empty(r.size)
        _kernels.kick_drift(x, v, f, inv_mass, moving, dt, damping, cap, box, periodic,
                            nlist.x_build, shift)
        if nlist.needs_rebuild(shift):
            nlist = neighbours.build(x, r, box, periodic, naive.SKIN)
            rebuilds += 1
    return x, v, rebuilds


def distributed_steps(x, r, typ, box, periodic, steps, how, fail_rank=None):
    """The step loop the engine will run: forces on owned + ghosts, kick_drift on the owned,
    halo update; at a rebuild, rebalance by work, migrate, new halo."""
    inv_mass, dt, damping, cap = damped_parameters(r)
    partition, owned = distribute(x, r, typ, box, how, extra={"v": np.zeros_like(x),
                                                               "inv_mass": inv_mass})

    def rebuild(partition, owned, local):
        if local is not None:
            owned["x"] = local.x[:local.n_owned].copy()
            weight = domain.work(local.nlist, local.n_owned)
            if domain.imbalance(COMM, float(weight.sum())) > 1.05:
                partition = domain.balance(COMM, owned["x"], weight, box)
            owned = domain.migrate(COMM, partition.owner(owned["x"]), owned)
        return partition, owned, domain.localize(COMM, partition, owned["x"], owned["r"],
                                                 owned["typ"], box, periodic, naive.SKIN)

    partition, owned, local = rebuild(partition, owned, None)
    rebuilds, migrated = 1, 0
    for step in range(steps):
        n = local.n_owned
        f = serial_forces(local.x, local.r, local.typ, box, periodic, local.nlist)[0]
        moving = np.ones(n, np.uint8)
        shift = np.empty(n)
        max_shift, kinetic = _kernels.kick_drift(local.x[:n], owned["v"], f[:n],
                                                 owned["inv_mass"], moving, dt, damping, cap,
                                                 box, periodic, local.nlist.x_build[:n], shift)
        if fail_rank == RANK and step == steps // 2:
            raise RuntimeError(f"rank {RANK} fails on purpose in step {step}")
        local.halo.update(local.x)
        domain.step_totals(COMM, np.zeros(n, bool), np.zeros(n), kinetic, max_shift)  # as engine
        if domain.needs_rebuild(COMM, local.nlist, n, shift):
            before = owned["ids"].copy()
            partition, owned, local = rebuild(partition, owned, local)
            rebuilds += 1
            migrated += int(not np.array_equal(before, owned["ids"]))
    owned["x"] = local.x[:local.n_owned].copy()
    moves = np.array([migrated], dtype=np.int64)
    COMM.Allreduce(MPI.IN_PLACE, moves, op=MPI.SUM)
    return gather_by_id(owned["ids"], owned["x"], owned["v"]), rebuilds, int(moves[0])


def check_steps(report, steps, fail_rank=None):
    for periodic in ([True, True, True], [True, True, False]):
        x, r, typ, box, periodic = naive.polydisperse(21, periodic, n_fines=4000)
        first, rebuilds, migrated = distributed_steps(x, r, typ, box, periodic, steps,
                                                      "strided", fail_rank)
        second, _, _ = distributed_steps(x, r, typ, box, periodic, steps, "blocks")
        if RANK != 0:
            continue
        x_s, v_s, rebuilds_s = serial_steps(x, r, typ, box, periodic, steps)
        _, x_d, v_d = first
        shift = naive.min_image(x_d - x_s, box, periodic)
        moved = naive.min_image(x_s - x, box, periodic)
        key = "periodic" if periodic.all() else "wall_z"
        report[f"steps_{key}"] = {
            "steps": steps, "rebuilds": [rebuilds, rebuilds_s], "ranks_migrated": migrated,
            "position_rel_error": float(np.max(np.abs(shift)) / np.max(np.abs(moved))),
            "velocity_rel_error": float(np.max(np.abs(v_d - v_s)) / np.max(np.abs(v_s))),
            "identical_for_other_start": bool(all(np.array_equal(a, b)
                                                  for a, b in zip(first, second)))}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("--fail-rank", type=int, default=None)
    parser.add_argument("--steps", type=int, default=24)
    args = parser.parse_args()
    report = {"ranks": SIZE}
    if args.fail_rank is not None:
        check_steps(report, args.steps, args.fail_rank)
        return
    for periodic in ([True, True, True], [True, True, False]):
        check_forces(periodic, report)
    check_balance(report)
    check_migration(report)
    check_empty_ranks(report)
    check_steps(report, args.steps)
    if RANK == 0:
        Path(args.out).write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
