"""Neighbour lists, overlaps and forces against the brute-force references in naive.py."""
import numpy as np
import pytest

from packing import _kernels, neighbours

from . import naive


def random_system(rng, n, ratio, box=(20.0, 16.0, 18.0), walls=(False, False, False)):
    """n spheres with radii log-uniform over 1.5·ratio^[-1/2, 1/2], uniformly placed."""
    r = 1.5 * ratio ** (rng.random(n) - 0.5)
    box = np.asarray(box)
    periodic = ~np.asarray(walls)
    x = rng.random((n, 3)) * box
    return x, r, box, periodic


CASES = [(1.0, (False, False, False)), (10.0, (False, False, False)),
         (12.0, (True, False, True)), (4.0, (True, True, True))]


@pytest.mark.parametrize("grid", ["hierarchical", "single"])
@pytest.mark.parametrize("ratio, walls", CASES)
def test_verlet_list_matches_brute_force(rng, grid, ratio, walls):
    x, r, box, periodic = random_system(rng, 150, ratio, walls=walls)
    skin = 0.4
    nl = neighbours.build(x, r, box, periodic, skin, grid=grid)
    want = naive.pairs_within(x, r, box, periodic, skin)
    got = [sorted(nl.nbr[nl.start[i]:nl.start[i + 1]].tolist()) for i in range(len(r))]
    assert got == want
    assert sum(map(len, want)) > len(r)  # the case is not trivially empty
    # one-pass build into slots sized by a previous build, and the overflow fallback
    for hint, passes in ((nl.own_counts, 1), (np.zeros(len(r), np.int64), 2)):
        timings = {}
        again = neighbours.build(x, r, box, periodic, skin, grid=grid, capacity_hint=hint,
                                 timings=timings)
        np.testing.assert_array_equal(again.start, nl.start)
        np.testing.assert_array_equal(again.nbr, nl.nbr)
        assert timings["search_passes"] == passes and timings["search"] >= 0


@pytest.mark.parametrize("side", ["finer", "coarser"])
def test_either_scan_side_gives_the_full_list(rng, monkeypatch, side):
    """Cross-level pairs found from the fine side or from the coarse side (both plans that
    scan_plan may choose) give the same full lists as brute force."""
    x, r, box, periodic = random_system(rng, 150, 12.0, walls=(True, False, False))
    auto = neighbours.scan_plan

    def forced(*args):
        both = auto(*args) | auto(*args).T
        return np.triu(both) if side == "finer" else np.tril(both)
    monkeypatch.setattr(neighbours, "scan_plan", forced)
    nl = neighbours.build(x, r, box, periodic, 0.4)
    assert nl.n_levels >= 3
    got = [sorted(nl.nbr[nl.start[i]:nl.start[i + 1]].tolist()) for i in range(len(r))]
    assert got == naive.pairs_within(x, r, box, periodic, 0.4)


def test_scan_plan_scans_each_pair_of_levels_once(rng):
    # fines spread thinly among grains: the grains' side scans the fine level
    r = np.concatenate([np.full(20, 50.0), np.full(2000, 1.0)])
    level_of, width, ncell, level_rmax = neighbours.grid_levels(r, (2000.0,) * 3, 1.0)
    scan = neighbours.scan_plan(r, level_of, width, ncell, level_rmax, 1.0)
    occupied = np.bincount(level_of, minlength=len(level_rmax)) > 0
    np.testing.assert_array_equal(scan | scan.T, occupied[:, None] & occupied[None, :])
    np.testing.assert_array_equal(scan & scan.T, np.diag(occupied))
    fine, coarse = level_of[-1], level_of[0]
    assert scan[coarse, fine] and not scan[fine, coarse]
    # as many spheres twice the size, in adjacent levels: the fines' side scans
    r = np.concatenate([np.full(2000, 2.0), np.full(2000, 1.0)])
    level_of, width, ncell, level_rmax = neighbours.grid_levels(r, (60.0,) * 3, 1.0)
    scan = neighbours.scan_plan(r, level_of, width, ncell, level_rmax, 1.0)
    assert scan[level_of[-1], level_of[0]] and not scan[level_of[0], level_of[-1]]


def test_small_periodic_box_counts_each_image_once(rng):
    # cells per axis < 3 on the coarse level: every cell is scanned once, not twice
    x, r, box, periodic = random_system(rng, 40, 3.0, box=(8.0, 9.0, 20.0))
    nl = neighbours.build(x, r, box, periodic, 0.5)
    got = [sorted(nl.nbr[nl.start[i]:nl.start[i + 1]].tolist()) for i in range(len(r))]
    assert got == naive.pairs_within(x, r, box, periodic, 0.5)


def test_levels_follow_sizes(rng):
    r = np.array([1.0, 1.0, 2.5, 5.0, 40.0])
    level_of, width, ncell, level_rmax = neighbours.grid_levels(r, (200.0,) * 3, 0.3)
    assert list(level_of) == sorted(level_of) and level_of[0] == 0
    size = (2 * r.min() + 0.3) * 2.0 ** level_of  # each sphere fits its level's size ...
    assert np.all(size >= 2 * r + 0.3) and np.all((level_of == 0) | (size / 2 < 2 * r + 0.3))
    assert level_rmax[level_of[-1]] == 40.0
    # ... and a sparse level has few cells per sphere (at most CELLS_PER_SPHERE, or 1)
    population = np.bincount(level_of, minlength=len(level_rmax))
    assert np.all(np.prod(ncell, axis=1) <= np.maximum(1, neighbours.CELLS_PER_SPHERE
                                                        * population))
    np.testing.assert_allclose(width * ncell, 200.0)


def test_counting_sort_is_a_stable_argsort(rng):
    keys = rng.integers(0, 50, 1000)
    order, key_start = _kernels.counting_sort(keys, 60)
    np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
    np.testing.assert_array_equal(key_start, np.searchsorted(np.sort(keys), np.arange(61)))


@pytest.mark.parametrize("walls", [(False, False, False), (True, False, True)])
def test_spheres_on_cell_boundaries(walls):
    """Centres exactly on cell faces (and on the periodic seam): rounding in the cell
    arithmetic must not drop a pair."""
    box = np.array([12.0, 12.0, 12.0])
    grid = np.arange(0.0, 12.0, 1.5)
    x = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), axis=-1).reshape(-1, 3)
    r = np.full(len(x), 0.5)
    r[::7] = 0.05  # two levels
    periodic = ~np.asarray(walls)
    for skin in (0.5, 0.55):  # cut-offs exactly at and just past the lattice spacing
        nl = neighbours.build(x, r, box, periodic, skin)
        got = [sorted(nl.nbr[nl.start[i]:nl.start[i + 1]].tolist()) for i in range(len(r))]
        assert got == naive.pairs_within(x, r, box, periodic, skin)


def run_forces(x, r, typ, smax, k, req, box, periodic, skin, law=0, attraction=None,
               push=0.0):
    nl = neighbours.build(x, r, box, periodic, skin)
    n = len(r)
    f, ms, own = np.zeros((n, 3)), np.zeros(n), np.zeros(n)
    conv, free = np.zeros(n, bool), np.zeros(n, bool)
    n_conv, max_overlap = _kernels.forces(
        x, r, typ, smax, k, req, nl.start, nl.nbr, box, periodic, law,
        skin if attraction is None else attraction, 0.0, push, f, ms, own, conv, free)
    assert n_conv == np.count_nonzero(conv) and max_overlap == max(ms.max(), 0.0)
    return f, ms, own, conv, free


@pytest.mark.parametrize("law", [0, 1], ids=_kernels.FORCE_LAWS)
@pytest.mark.parametrize("ratio, walls", CASES)
def test_forces_overlaps_convergence_match_brute_force(rng, law, ratio, walls):
    x, r, box, periodic = random_system(rng, 120, ratio, walls=walls)
    typ = (r > np.median(r)).astype(np.int32)
    smax, k = np.array([0.05, 0.02]), np.array([1.0, 2.5])
    req = np.array([True, False])
    skin, push = 0.5, 0.2
    f, ms, own, conv, free = run_forces(x, r, typ, smax, k, req, box, periodic, skin, law,
                                        push=push)
    # max σ over the partners within the attraction range (−inf if none) and the walls; the
    # same over the partners at least as large only
    np.testing.assert_allclose(ms, naive.max_overlaps(x, r, box, periodic, within=skin),
                               rtol=1e-12, atol=1e-12)
    want_own = naive.max_overlaps(x, r, box, periodic, within=skin, larger_only=True)
    np.testing.assert_allclose(own, want_own, rtol=1e-12, atol=1e-12)
    assert np.any(own == ms) and (ratio == 1.0 or np.any(own < ms))  # equal radii: all own
    np.testing.assert_array_equal(conv, naive.converged(x, r, typ, smax, req, box, periodic))
    want = naive.window_forces(x, r, typ, smax, k, box, periodic, skin, push=push,
                               hertz=law == 1)
    np.testing.assert_allclose(f, want, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(free, np.all(want == 0, axis=1))
    assert np.any(f != 0) and np.any(conv | ~conv)


def test_window_analytic_two_spheres():
    """Repulsion below dx_min, zero inside the window, attraction beyond contact."""
    box, periodic = np.full(3, 100.0), np.ones(3, bool)
    r = np.array([2.0, 1.0])
    smax, k = np.array([0.1]), np.array([3.0])
    typ = np.zeros(2, np.int32)
    ell = 2.0  # smaller diameter
    for d, expected_on_0 in [(2.5, -3.0 * ell * (3.0 - 0.1 * ell - 2.5)),  # repelled (−x)
                             (2.9, 0.0), (2.99, 0.0),                      # in the window
                             (3.2, 3.0 * ell * 0.2)]:                       # attracted (+x)
        x = np.array([[50.0, 50, 50], [50.0 + d, 50, 50]])
        f, ms, _, conv, _ = run_forces(x, r, typ, smax, k, np.array([True]), box, periodic,
                                       0.5)
        assert f[0, 0] == pytest.approx(expected_on_0)
        assert f[1, 0] == pytest.approx(-expected_on_0)
        assert ms[0] == pytest.approx((3.0 - d) / ell)
        assert conv[0] == (0 < (3.0 - d) / ell <= 0.1)


def test_wall_contact_counts_and_repels():
    box, periodic = np.array([50.0, 50, 50]), np.array([True, True, False])
    x = np.array([[10.0, 10, 0.5], [30.0, 30, 49.0]])
    r = np.array([1.0, 1.0])
    f, ms, own, conv, _ = run_forces(x, r, np.zeros(2, np.int32), np.array([0.1]),
                                     np.array([1.0]), np.array([True]), box, periodic, 0.3)
    assert f[0, 2] > 0 and ms[0] == pytest.approx(0.25) and not conv[0]
    np.testing.assert_array_equal(own, ms)  # a wall is the sphere's own to resolve
    assert f[1, 2] == 0 and ms[1] == pytest.approx(0.0) and not conv[1]  # touching σ=0: no


def test_kick_drift_caps_and_wraps():
    x = np.array([[9.99, 5.0, 5.0], [5.0, 5.0, 5.0]])
    v = np.zeros((2, 3))
    f = np.array([[1e6, 0, 0], [0, 0, 0]])
    box, periodic = np.full(3, 10.0), np.ones(3, bool)
    x_build, shift = x.copy(), np.empty(2)
    x_build[1, 0] = 4.9
    max_shift, kinetic = _kernels.kick_drift(x, v, f, np.ones(2), np.array([1, 0], np.uint8),
                                             0.1, 0.0, 0.05, box, periodic, x_build, shift)
    np.testing.assert_allclose(shift, [0.05, 0.1])  # across the seam; the resting one's build
    assert max_shift == pytest.approx(0.1)
    assert x[0, 0] == pytest.approx(0.04) and np.all(x[1] == 5.0)
    assert kinetic == pytest.approx(0.5 * 0.5 ** 2)


def test_idle_search_forces():
    n = 4
    f = np.zeros((n, 3))
    force_free = np.array([True, True, False, True])
    converged = np.array([False, False, False, True])
    moving = np.array([1, 1, 1, 1], np.uint8)
    search_dir = np.array([[0, 0, 1.0], [0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])
    need = np.zeros(n, bool)
    count = _kernels.idle_search(f, force_free, converged, moving, np.full(n, 0.5), 3.0,
                                 search_dir, need)
    assert count == 1 and list(need) == [False, True, False, False]
    np.testing.assert_allclose(f[0], [0, 0, 6.0])      # force_per_mass × m along its direction
    assert np.all(f[1:] == 0)
    assert np.all(search_dir[2] == 0) and np.all(search_dir[3] == 0)  # not idle: dropped
