"""packing.domain: the serial pieces against slow references in-process, and the distributed
layer under ``mpiexec -n 2`` and ``-n 3`` against the serial kernels."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from packing import _kernels, _kernels_domain, domain, neighbours

from . import naive

CHECKS = Path(__file__).with_name("packing_domain_checks.py")
MPIEXEC = Path(sys.executable).with_name("mpiexec")


class OneProcessHoldsAll:
    """A communicator of ``size`` ranks on which this process holds every sphere: reductions
    are copies, so :func:`domain.balance` computes the partition of the global set."""

    def __init__(self, size):
        self.size = size

    def Get_size(self):
        return self.size

    def Allreduce(self, send, recv, op):
        recv[...] = send


# --------------------------------------------------------------------------- in-process
@pytest.mark.parametrize("n_ranks", [1, 2, 3, 5, 8])
def test_bisection_owner_is_the_sub_box_holding_the_centre(n_ranks):
    x, r, typ, box, periodic = naive.polydisperse(1, [True, True, False], n_fines=2000)
    partition = domain.balance(OneProcessHoldsAll(n_ranks), x, np.ones(r.size), box)
    owner = partition.owner(x)
    for b in range(n_ranks):
        np.testing.assert_array_equal(owner == b, naive.in_sub_box(x, partition.lo[b],
                                                                   partition.hi[b]))
    volume = np.prod(partition.hi - partition.lo, axis=1)
    assert volume.sum() == pytest.approx(np.prod(box))
    counts = np.bincount(owner, minlength=n_ranks)
    assert counts.max() / counts.mean() < 1.01


def test_a_scaled_partition_keeps_every_owner():
    x, r, typ, box, periodic = naive.polydisperse(3, [True, True, False], n_fines=1000)
    partition = domain.balance(OneProcessHoldsAll(5), x, np.ones(r.size), box)
    factor = np.array([0.9, 1.0, 0.8])
    np.testing.assert_array_equal(partition.scaled(factor).owner(x * factor), partition.owner(x))


def test_balance_by_work_shares_the_weight_of_a_sedimented_pile():
    x, r, typ, box, periodic = naive.polydisperse(2, [True, True, False], n_fines=6000,
                                                  box=(36.0, 36.0, 72.0), sediment=True)
    weight = domain.work(neighbours.build(x, r, box, periodic, naive.SKIN))
    for n_ranks in (2, 3, 4):
        by_count = domain.balance(OneProcessHoldsAll(n_ranks), x, np.ones(r.size), box)
        by_work = domain.balance(OneProcessHoldsAll(n_ranks), x, weight, box)
        share = [np.bincount(p.owner(x), weights=weight, minlength=n_ranks)
                 for p in (by_count, by_work)]
        assert share[1].max() / share[1].mean() < 1.05, share[1]
        assert share[0].max() / share[0].mean() > 1.2, share[0]  # the input is inhomogeneous


@pytest.mark.parametrize("periodic", [[True, True, True], [False, True, False]])
def test_ghost_mask_through_candidate_cells_matches_the_all_cells_reference(rng, periodic):
    n, n_ranks, rank, box = 300, 4, 2, np.array([20.0, 16.0, 12.0])
    periodic = np.array(periodic)
    x, r = rng.random((n, 3)) * box, rng.uniform(0.1, 2.0, n)
    # this rank's cells: slabs across x (some spheres unlisted: -1)
    own_cell = np.where(rng.random(n) < 0.1, -1, np.floor(x[:, 0] / box[0] * 6).astype(int))
    groups = [np.flatnonzero(own_cell == a) for a in range(6)]
    own_lo = np.array([x[g].min(axis=0) for g in groups])
    own_hi = np.array([x[g].max(axis=0) for g in groups])
    own_rmax = np.array([r[g].max() for g in groups])
    # the other ranks' cells (rank 2 has none listed in the table: its own are apart)
    corner = rng.random((14, 3)) * box
    cell_lo, cell_hi = corner, np.minimum(corner + rng.random((14, 3)) * 3.0, box)
    cell_rmax = rng.uniform(0.1, 3.0, 14)
    cell_start = np.array([0, 4, 4, 4, 14])
    cell_rank = np.repeat(np.arange(n_ranks), np.diff(cell_start))
    start, candidates = domain.candidate_cells(own_lo, own_hi, own_rmax, rank, cell_start,
                                               cell_lo, cell_hi, cell_rmax, box, periodic,
                                               0.3, 0.0)
    fast = domain.ghost_mask(x, r, own_cell, start, candidates, cell_rank, cell_lo, cell_hi,
                             cell_rmax, n_ranks, box, periodic, 0.3, 0.0)
    slow = naive.ghost_mask(x, r, rank, cell_start, cell_lo, cell_hi, cell_rmax, box,
                            periodic, 0.3)
    listed = own_cell >= 0
    np.testing.assert_array_equal(fast[listed], slow[listed])
    assert not fast[~listed].any()
    assert 0 < fast.sum() and candidates.size < len(groups) * cell_lo.shape[0]


def test_cell_binning_matches_the_reference(rng):
    x, r = rng.random((500, 3)) * 10.0 - 1.0, rng.uniform(0.1, 1.0, 500)
    lo, hi = np.array([0.0, 2.0, 1.0]), np.array([8.0, 8.0, 9.0])
    cell_of, cell_lo, cell_hi, cell_rmax = _kernels_domain.bin_cells(x, r, lo, hi, 4)
    expected = naive.bin_cells(x, lo, hi, 4)
    np.testing.assert_array_equal(cell_of, expected)
    for c in np.unique(expected):
        members = expected == c
        np.testing.assert_array_equal(cell_lo[c], x[members].min(axis=0))
        np.testing.assert_array_equal(cell_hi[c], x[members].max(axis=0))
        assert cell_rmax[c] == r[members].max()
    empty = np.setdiff1d(np.arange(64), expected)
    assert np.all(cell_rmax[empty] == -np.inf)


def test_single_rank_layer_equals_the_serial_kernels():
    x, r, typ, box, periodic = naive.polydisperse(4, [True, False, True], n_fines=2000)
    comm = MPI.COMM_SELF
    partition = domain.balance(comm, x, np.ones(r.size), box)
    local = domain.localize(comm, partition, x, r, typ, box, periodic, naive.SKIN)
    assert local.halo.n_ghosts == 0
    serial = neighbours.build(x, r, box, periodic, naive.SKIN)
    np.testing.assert_array_equal(local.nlist.start, serial.start)
    moved = domain.migrate(comm, partition.owner(x), {"x": x, "ids": np.arange(r.size)[::-1]})
    np.testing.assert_array_equal(moved["ids"], np.arange(r.size))
    np.testing.assert_array_equal(moved["x"], x[::-1])


def test_build_local_empties_the_ghost_rows():
    x, r, typ, box, periodic = naive.polydisperse(6, [True, True, True], n_fines=500)
    halo = domain.Halo(comm=MPI.COMM_SELF, n_owned=300, send_index=np.zeros(0, np.int64),
                       send_counts=np.zeros(1, np.int64), recv_counts=np.zeros(1, np.int64),
                       source=np.zeros(0, np.int32))
    nlist = domain.build_local(halo, x, r, box, periodic, naive.SKIN)
    full = neighbours.build(x, r, box, periodic, naive.SKIN)
    np.testing.assert_array_equal(nlist.start[:301], full.start[:301])
    assert np.all(nlist.start[301:] == full.start[300]) and nlist.nbr.size == full.start[300]


def test_rebuild_test_and_step_totals_on_one_rank():
    x, r, typ, box, periodic = naive.polydisperse(8, [True, True, True], n_fines=300)
    nlist = neighbours.build(x, r, box, periodic, naive.SKIN)
    comm = MPI.COMM_SELF
    assert not domain.needs_rebuild(comm, nlist, r.size, 0.2 * naive.SKIN)
    assert domain.needs_rebuild(comm, nlist, r.size, 0.6 * naive.SKIN)
    shift = np.full(r.size, 0.05 * naive.SKIN)
    shift[3] = 0.9 * naive.SKIN  # one mover: a pair closes by at most its two shifts
    assert not domain.needs_rebuild(comm, nlist, r.size, shift)
    shift[5] = 0.15 * naive.SKIN
    assert domain.needs_rebuild(comm, nlist, r.size, shift)
    grown = r.copy()
    grown[7] += 0.5 * naive.SKIN  # growth counts as movement
    assert not domain.needs_rebuild(comm, nlist, r.size, 0.2 * naive.SKIN, grown)
    grown[7] += 0.2 * naive.SKIN
    assert domain.needs_rebuild(comm, nlist, r.size, 0.2 * naive.SKIN, grown)
    # a box shrunk by 1 − S brings a pair at the list range closer by (1 − S)(r_i + r_j + skin):
    # the two largest spheres decide
    scale = 1.0 - naive.SKIN / (np.sort(r)[-2:].sum() + naive.SKIN)
    assert not domain.needs_rebuild(comm, nlist, r.size, 0.0, None, 1.0 - 0.99 * (1.0 - scale))
    assert domain.needs_rebuild(comm, nlist, r.size, 0.0, None, 1.0 - 1.01 * (1.0 - scale))
    converged = np.arange(r.size) % 3 == 0
    max_sigma = np.where(converged, -0.1, 0.05)
    totals = domain.step_totals(comm, converged, max_sigma, 2.5, 0.125)
    assert totals == domain.StepTotals(n_converged=int(converged.sum()), n_spheres=r.size,
                                       max_overlap=0.05, kinetic_energy=2.5, max_shift=0.125)


# --------------------------------------------------------------------------- under MPI
def _launch(n_ranks, *args, timeout):
    if not MPIEXEC.exists():
        pytest.skip("mpiexec not found beside the interpreter")
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    t0 = time.monotonic()
    result = subprocess.run([str(MPIEXEC), "-n", str(n_ranks), sys.executable, "-m", "mpi4py",
                             str(CHECKS), *map(str, args)], capture_output=True, text=True,
                            timeout=timeout, env=env)
    return result, time.monotonic() - t0


@pytest.fixture(scope="module")
def warm_cache():
    """Compile every kernel the ranks use once, serially (concurrent cache writes race)."""
    x, r, typ, box, periodic = naive.polydisperse(0, [True, True, False], n_fines=200)
    local = domain.localize(MPI.COMM_SELF, domain.balance(MPI.COMM_SELF, x, np.ones(r.size),
                                                          box), x, r, typ, box, periodic, 0.5)
    n = r.size
    f, s, o = np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    c, z = np.zeros(n, bool), np.zeros(n, bool)
    _kernels.forces(x, r, typ, naive.SIGMA_MAX, naive.STIFFNESS, naive.REQUIRE_CONTACT,
                    local.nlist.start, local.nlist.nbr, box, periodic, 0, 0.5, 0.0, 0.2, f, s,
                    o, c, z)
    _kernels.kick_drift(x.copy(), np.zeros((n, 3)), f, np.ones(n), np.ones(n, np.uint8), 0.1,
                        1.0, 0.1, box, periodic, x, np.empty(n))
    local.nlist.needs_rebuild(np.zeros(n), r)


@pytest.fixture(scope="module", params=[2, 3])
def report(request, warm_cache, tmp_path_factory):
    out = tmp_path_factory.mktemp("domain") / f"report_{request.param}.json"
    result, _ = _launch(request.param, out, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["periodic", "wall_z"])
def test_distributed_forces_equal_the_serial_kernel(report, case):
    got = report[case]
    assert got["radius_ratio"] >= 20
    assert got["ids_exact"] and got["n_spheres"] == got["n"] == sum(got["owned"])
    assert all(got["owner_ok"]) and all(got["owned_in_sub_box"])
    assert got["force_rel_error"] < 1e-12
    assert got["max_sigma_equal"] and got["converged_equal"] and got["force_free_equal"]
    assert got["n_converged"][0] == got["n_converged"][1]
    assert got["max_overlap"][0] == got["max_overlap"][1]
    # dense enough to test forces: most spheres repelled or attracted, many touching
    assert got["forced"] > 0.5 * got["n"] and got["touching"] > 0.2 * got["n"]


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["periodic", "wall_z"])
def test_every_interacting_sphere_is_a_ghost_and_fines_have_a_thin_halo(report, case):
    got = report[case]
    assert got["missing_ghosts"] == [0] * report["ranks"]
    assert all(got["ghosts_foreign"]) and all(got["ghosts_unique"])
    assert all(g >= q for g, q in zip(got["ghosts"], got["required_ghosts"]))
    thin, thick = sum(got["ghosts"]), sum(got["ghosts_largest_sphere_halo"])
    assert thin < 0.3 * thick, (thin, thick)


@pytest.mark.mpi
def test_migration_keeps_every_sphere_and_its_state(report):
    got = report["migration"]
    assert got["owner_ok"] and got["ids_exact"] and got["dtypes_kept"]
    assert all(got["arrays_equal"].values()), got["arrays_equal"]


@pytest.mark.mpi
def test_ranks_that_own_nothing_take_part(report):
    got = report["empty_ranks"]
    assert got["owned"].count(0) == report["ranks"] - 1 and sum(got["owned"]) == 40
    assert got["force_rel_error"] < 1e-12


@pytest.mark.mpi
def test_balance_by_pairs_levels_a_sedimented_pile(report):
    got = report["balance"]
    assert got["imbalance_by_work_partition"] < 1.05, got
    assert got["imbalance_by_count_partition"] > 1.2, got


@pytest.mark.mpi
@pytest.mark.parametrize("case", ["steps_periodic", "steps_wall_z"])
def test_damped_steps_with_migration_follow_the_serial_run(report, case):
    got = report[case]
    assert got["rebuilds"][0] == got["rebuilds"][1] >= 3
    assert got["ranks_migrated"] > 0
    assert got["position_rel_error"] < 1e-12 and got["velocity_rel_error"] < 1e-12
    assert got["identical_for_other_start"]


@pytest.mark.mpi
def test_a_failing_rank_aborts_the_job_within_seconds(warm_cache, tmp_path):
    result, seconds = _launch(2, tmp_path / "never.json", "--fail-rank", 1, "--steps", 8,
                              timeout=60)
    assert result.returncode != 0
    assert "rank 1 fails on purpose" in result.stderr
    assert seconds < 30, seconds
    assert not (tmp_path / "never.json").exists()
