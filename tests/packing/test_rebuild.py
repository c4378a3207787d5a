"""The Verlet rebuild test is exact: no pair that touches is ever missing from the list.

Checked against brute-force pair searches (``naive.pairs_closer_than``): head-on moves,
radius growth and box shrinks that close an unlisted pair by about its own gap, and every
step of real runs with box and radii compaction, walls and the radius aid."""
import numpy as np
import pytest

import packing
from packing import _kernels, engine, neighbours

from . import naive

pytestmark = pytest.mark.usefixtures("one_numba_thread")

SKIN = 0.8


def listed_pairs(nlist, n):
    """The list's pairs (i, j), i < j, among its first n spheres."""
    i = np.repeat(np.arange(n), np.diff(nlist.start[:n + 1]))
    j = nlist.nbr[:nlist.start[n]].astype(np.int64)
    keep = (i < j) & (j < n)
    return set(zip(i[keep].tolist(), j[keep].tolist()))


def min_image(d, box, periodic):
    return np.where(periodic, d - box * np.round(d / box), d)


def closure_bounds(x, r, x_build, r_build, box, periodic, scale, skin):
    """Per-sphere closure bound, written plainly: displacement + radius growth + share of
    the box shrink."""
    shift = np.linalg.norm(min_image(x - x_build, box, periodic), axis=1)
    return shift + (r - r_build) + (1.0 - scale) * (r_build + 0.5 * skin)


def test_largest_two_closures_matches_a_sort(rng):
    for n in (0, 1, 2, 255, 256, 257, 3000):
        shift, r_build = rng.uniform(0, 1, n), rng.uniform(1, 2, n)
        r = r_build * rng.uniform(0.95, 1.05, n)
        top = _kernels.largest_two_closures(shift, r, r_build, 0.01, 0.4)
        bounds = np.sort(np.concatenate([[-np.inf, -np.inf],
                                         shift + r - r_build + 0.01 * (r_build + 0.4)]))
        assert top == pytest.approx((bounds[-1], bounds[-2]), rel=1e-14)


def test_an_unlisted_pair_never_touches_without_a_rebuild(rng):
    """Close the nearest unlisted pairs head-on by 0.5–1.5 × their gap, the closure split
    at random between the two displacements, the two radius growths and a box shrink: a
    contact missing from the list always comes with a rebuild, and far movers alone (which
    "2 × the largest bound > skin" would rebuild for) do not force one."""
    n = 200
    box0 = np.full(3, 22.0)
    periodic = np.ones(3, bool)
    x0 = rng.uniform(0, box0, (n, 3))
    r0 = (0.3 ** -2 - rng.uniform(0, 1, n) * (0.3 ** -2 - 3.0 ** -2)) ** -0.5  # r^-3 law
    nlist = neighbours.build(x0, r0, box0, periodic, SKIN)
    listed = listed_pairs(nlist, n)
    near = sorted(naive.pairs_closer_than(x0, r0, box0, periodic, 3 * SKIN) - listed)
    missed = spared = 0
    for trial in range(300):
        i, j = near[rng.integers(len(near))]
        sep = min_image(x0[j] - x0[i], box0, periodic)
        distance = np.linalg.norm(sep)
        gap = distance - r0[i] - r0[j]
        assert gap >= SKIN  # unlisted
        move_i, move_j, grow_i, grow_j, squeeze = rng.dirichlet(np.ones(5)) \
            * rng.uniform(0.5, 1.5) * gap
        scale = 1.0 - squeeze / distance  # the pair comes closer by (1 − S)·d
        box, x_build = box0 * scale, x0 * scale
        x = x_build + rng.uniform(-0.05, 0.05, (n, 3)) * SKIN  # everybody jitters
        x[i], x[j] = x_build[i], x_build[j]
        unit = sep / distance
        x[i] += move_i * unit
        x[j] -= move_j * unit
        x %= box
        r = r0.copy()
        r[i] += grow_i
        r[j] += grow_j
        shift = np.linalg.norm(min_image(x - x_build, box, periodic), axis=1)
        rebuild = nlist.needs_rebuild(shift, r, scale)
        bounds = closure_bounds(x, r, x_build, r0, box, periodic, scale, SKIN)
        assert rebuild == (np.sort(bounds)[-2:].sum() > SKIN)
        touching = naive.pairs_closer_than(x, r, box, periodic, 0.0)
        if touching - listed:
            missed += 1
            assert rebuild, (trial, touching - listed)
        elif 2 * bounds.max() > SKIN and not rebuild:
            spared += 1
    assert missed > 50 and spared > 5  # both sides of the test were exercised


def test_scalar_and_per_sphere_shifts():
    """A scalar displacement counts for every sphere: 2 × shift against the skin."""
    x = np.array([[1.0, 1.0, 1.0], [5.0, 5.0, 5.0], [9.0, 9.0, 9.0]])
    r = np.ones(3)
    nlist = neighbours.build(x, r, np.full(3, 12.0), np.ones(3, bool), SKIN)
    assert not nlist.needs_rebuild(0.5 * SKIN)
    assert nlist.needs_rebuild(0.51 * SKIN)
    assert not nlist.needs_rebuild(np.array([0.9, 0.1, 0.0]) * SKIN)
    assert nlist.needs_rebuild(np.array([0.9, 0.0, 0.11]) * SKIN)


SQUEEZE = {"box": [11, 11, 11], "walls": ["z"], "seed": 3,
           "types": {"big": {"count": 6, "radius": {"law": "uniform", "min": 1.2, "max": 1.6},
                             "sigma_max": 0.05},
                     "small": {"count": 300, "radius": {"law": "power", "exponent": -3,
                                                        "min": 0.4, "max": 1.0},
                               "sigma_max": 0.02}},
           "neighbour": {"skin": 0.5},
           "engine": {"radius_rate": 1e-3, "radius_bound": 0.05, "radius_patience": 5,
                      "max_displacement": 0.2},
           "protocol": [{"name": "box", "until": "max_steps", "max_steps": 300,
                         "compaction": {"mode": "box", "target_solid_fraction": 0.3,
                                        "rate": 5e-4, "axes": ["x", "z"]}},
                        {"name": "radii", "until": "max_steps", "max_steps": 200,
                         "compaction": {"mode": "radii", "target_solid_fraction": 0.36,
                                        "rate": 5e-4}}]}


def test_every_step_of_a_compacting_run_lists_every_touching_pair(monkeypatch):
    """After every step's rebuild decision, the list holds every pair closer than
    r_i + r_j + (skin − the two largest closure bounds), in particular every touching pair;
    the run compacts the box, then the radii, with walls and the radius aid."""
    seen = {"steps": 0, "spared": 0, "rebuilds": 0, "boxes": set(), "grew": False}
    original = engine._Run.on_step

    def check(run, stage):
        original(run, stage)
        n = stage.state.r.size
        x, r, nlist = stage.local.x[:n], stage.local.r[:n], stage.nlist
        bounds = closure_bounds(x, r, nlist.x_build[:n], nlist.r_build[:n], stage.box,
                                stage.periodic, stage.scale_since_build, stage.skin)
        margin = stage.skin - np.sort(bounds)[-2:].sum()
        assert margin >= 0.0
        listed = listed_pairs(nlist, n)
        assert naive.pairs_closer_than(x, r, stage.box, stage.periodic, 0.0) <= listed
        assert naive.pairs_closer_than(x, r, stage.box, stage.periodic,
                                       margin * (1 - 1e-9)) <= listed
        shift = np.linalg.norm(min_image(x - nlist.x_build[:n], stage.box, stage.periodic),
                               axis=1)
        old_test = shift.max() + max((r - nlist.r_build[:n]).max(), 0.0) > 0.5 * stage.skin
        seen["spared"] += int(old_test)  # the list lived on where the old test rebuilt
        seen["steps"] += 1
        seen["rebuilds"] = max(seen["rebuilds"], stage.rebuilds)
        seen["boxes"].add(tuple(stage.box))
        seen["grew"] |= bool(np.any(r > stage.state.r0 * 1.001)) or stage.index == 1

    monkeypatch.setattr(engine._Run, "on_step", check)
    p = packing.run(SQUEEZE)
    summary = {k: v if k != "boxes" else len(v) for k, v in seen.items()}
    assert seen["steps"] == p.steps == 500, summary
    assert len(seen["boxes"]) > 100 and p.box[1] == 11 and p.box[0] < 10.5, summary
    assert p.box[0] == p.box[2] and seen["rebuilds"] > 5 and seen["grew"], summary
    assert seen["spared"] > 10, summary
