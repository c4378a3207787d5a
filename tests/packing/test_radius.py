"""The radius aid: stuck detection, who shrinks, and the solid volume each type keeps."""
import math

import numpy as np
import pytest

import packing
from packing import _kernels

from . import naive

pytestmark = pytest.mark.usefixtures("one_numba_thread")

DT, DAMPING = 0.0707, 0.707  # the engine's derived values for k = 1, m = r², r_min = 1


def test_relaxation_steps_underdamped_and_overdamped():
    # underdamped: the envelope decays at γ/2
    assert _kernels.relaxation_steps(4.0, DAMPING, DT) == pytest.approx(2 / (DAMPING * DT))
    # overdamped: the slow root of λ² − γλ + ω² = 0
    omega2 = 0.01
    slow = (DAMPING - math.sqrt(DAMPING ** 2 - 4 * omega2)) / 2
    assert slow ** 2 - DAMPING * slow + omega2 == pytest.approx(0.0, abs=1e-15)
    assert _kernels.relaxation_steps(omega2, DAMPING, DT) == pytest.approx(1 / (slow * DT))
    assert _kernels.relaxation_steps(omega2, 0.0, DT) == np.inf


def run_aid(violations, r, inv_mass, steps, patience=10, rate=1e-3, bound=0.05):
    """Apply the aid's kernels for ``steps`` steps to isolated spheres whose own violation
    at step t is ``violations(t)``; return the radii after each step."""
    n = r.size
    r, r0, typ = r.copy(), r.copy(), np.zeros(n, np.int32)
    best, stuck, shrinking = np.full(n, np.inf), np.zeros(n, np.int64), np.zeros(n, bool)
    radii = []
    for t in range(steps):
        own = violations(t)  # with σ_max = 0, the own overlap is the violation
        # room: what the violation leaves (shrink by the overlap beyond the window)
        room = r * (1 - own)
        _kernels.track_stuck(own, np.zeros(1), typ, np.zeros(n, bool), np.ones(n, np.uint8),
                             r0, inv_mass, np.array([1.0]), DT, DAMPING, patience, 3.0, 0.01,
                             best, stuck, shrinking)
        _kernels.resize(np.arange(n), room, shrinking, r, r0, typ, rate, bound, np.zeros(1))
        radii.append(r.copy())
    return np.array(radii)


def test_wedged_light_sphere_shrinks_and_slowly_relaxing_heavy_one_does_not():
    r = np.array([1.0, 50.0, 50.0])
    inv_mass = 1 / r ** 2
    heavy_steps = _kernels.relaxation_steps(2 / 50.0, DAMPING, DT)  # ω² = k·2r/m
    assert heavy_steps > 100  # the heavy sphere's own relaxation time, in steps
    steps = int(2.5 * heavy_steps)

    def violations(t):  # a wedged light sphere; a heavy one relaxing at its own pace;
        # a heavy one wedged (flat violation)
        return np.array([0.02, 0.02 * math.exp(-t / heavy_steps), 0.02])

    radii = run_aid(violations, r, inv_mass, steps)
    light, relaxing, wedged_heavy = radii[:, 0], radii[:, 1], radii[:, 2]
    first_light = int(np.argmax(light < 1.0))
    light_wait = 3 * _kernels.relaxation_steps(2.0, DAMPING, DT)  # 3 relaxation times
    assert light_wait < heavy_steps
    assert light_wait <= first_light <= light_wait + 2
    assert light[-1] < 1.0
    assert np.all(relaxing == 50.0)         # decreasing violation: never stuck
    assert np.all(wedged_heavy == 50.0)     # stuck only after 3 of its relaxation times
    radii = run_aid(violations, r, inv_mass, int(3.2 * heavy_steps))
    assert radii[-1, 2] < 50.0 and radii[-1, 1] == 50.0


def test_shrink_stops_at_the_room_and_bound_and_regrowth_returns_to_r0():
    r = np.array([2.0])
    radii = run_aid(lambda t: np.array([0.01]), r, 1 / r ** 2, 400, rate=1e-2, bound=0.05)
    assert radii[-1, 0] == pytest.approx(2.0 * 0.95)  # the bound (room follows the radius)
    # once its violation is gone, a shrunk sphere grows while its type lacks volume (at the
    # type's rate): past r0 up to the bound (it compensates then), never past its room
    for room, lacking, expected in ((5.0, 1e-2, 2.1), (5.0, 0.0, 1.9), (1.95, 1e-2, 1.95)):
        r0, r = np.array([2.0]), np.array([1.9])
        for _ in range(50):
            _kernels.resize(np.zeros(1, np.int64), np.array([room]), np.zeros(1, bool), r, r0,
                            np.zeros(1, np.int32), 1e-2, 0.05, np.array([lacking]))
        assert r[0] == expected


def test_radius_room_against_brute_force():
    rng = np.random.default_rng(4)
    n, box = 60, np.array([12.0, 12.0, 12.0])
    periodic = np.array([True, False, True])
    x = rng.random((n, 3)) * box
    r = np.where(rng.random(n) < 0.2, rng.uniform(1.5, 2.0, n), rng.uniform(0.4, 0.8, n))
    typ = (r > 1.0).astype(np.int32)
    sigma_max_t = np.array([0.05, 0.1])
    nl = packing.neighbours.build(x, r, box, periodic, 0.5)
    rows = np.arange(n)
    room, own_room = np.empty(n), np.empty(n)
    _kernels.radius_room(x, r, typ, sigma_max_t, nl.start, nl.nbr, box, periodic, rows, 0.1,
                         room, own_room)
    for i in range(n):
        partners = nl.nbr[nl.start[i]:nl.start[i + 1]]
        for limit, group in ((room[i], partners), (own_room[i], [j for j in partners
                                                                  if r[j] >= r[i]])):
            if limit == 0.0:  # i's centre inside a partner: no radius keeps that pair
                assert any(np.linalg.norm(naive.separation(x, i, j, box, periodic)) <= r[j]
                           for j in group)
                continue
            grown = r.copy()
            grown[i] = limit
            excess = [naive.overlap(x, grown, i, j, box, periodic)
                      - 0.9 * min(sigma_max_t[typ[i]], sigma_max_t[typ[j]]) for j in group]
            excess += [(limit - h) / (2 * limit) - 0.9 * sigma_max_t[typ[i]]
                       for a in range(3) if not periodic[a] for h in (x[i, a], box[a] - x[i, a])]
            assert max(excess) == pytest.approx(0.0, abs=1e-9)  # at the target, none beyond


def two_types(rate, mass, solid_fraction, seed=5, patience=20):
    """Grains and fines packed from a dense random start, where some get wedged; the
    converged fraction stalls for 20 steps at times, which opens the aid."""
    return {"box": [22, 22, 22], "seed": seed, "solid_fraction": solid_fraction,
            "types": {"grains": {"fraction": 0.04, "mass": mass, "sigma_max": 0.04,
                                 "radius": {"law": "uniform", "min": 3.0, "max": 5.0}},
                      "fines": {"fraction": 0.96, "mass": mass, "sigma_max": 0.04,
                                "radius": {"law": "power", "exponent": -3, "min": 0.6,
                                           "max": 1.2}}},
            "engine": {"max_steps": 20000, "radius_rate": rate, "radius_bound": 0.05,
                       "radius_patience": patience}}


@pytest.mark.parametrize("mass, solid_fraction", [("area", 0.65), ("volume", 0.5)])
def test_radius_changes_keep_each_types_solid_volume(mass, solid_fraction):
    cfg = two_types(1e-3, mass, solid_fraction)
    p = packing.run(cfg)
    drawn = packing.run(dict(cfg, engine={"max_steps": 1, "until": "max_steps"})).radius
    assert p.converged
    ok = naive.converged(p.center, p.radius, p.type, p.sigma_max, np.array([True, True]),
                         p.box, p.periodic)
    assert ok.all()
    report = p.config["run"]["size_report"]
    changed = np.abs(p.radius / drawn - 1)
    assert changed.max() > 0.01  # the aid did act
    assert p.config["run"]["stages"][-1]["radius_aid_steps"] > 0
    for t, name in enumerate(p.type_names):
        mine = p.type == t
        kept = np.sum(p.radius[mine] ** 3) / np.sum(drawn[mine] ** 3) - 1
        assert report[name]["volume_change"] == pytest.approx(kept, abs=1e-12)
        assert abs(kept) <= 0.003, name
        assert report[name]["max_relative_change"] == pytest.approx(changed[mine].max())
    assert p.config["run"]["warnings"] == []


def test_volume_warnings_name_the_type_that_lost_volume():
    report = {"grains": {"volume_change": -0.037}, "fines": {"volume_change": -0.004}}
    assert packing.engine.volume_warnings(report) == [
        "grains lost 3.7 % of its solid volume to radius changes"]


def test_aid_waits_for_a_stall_of_the_converged_fraction():
    """Stuck spheres shrink only once the stage's converged fraction has stalled for
    ``radius_patience`` steps: a run without such a stall takes the trajectory of the run
    without the aid, bit for bit, and says the aid never opened."""
    cfg = two_types(1e-3, "area", 0.65, patience=100)
    aided, plain = packing.run(cfg), packing.run(two_types(0.0, "area", 0.65))
    assert aided.converged and aided.steps == plain.steps
    assert np.array_equal(aided.center, plain.center)
    assert np.array_equal(aided.radius, plain.radius)
    assert aided.config["run"]["stages"][-1]["radius_aid_steps"] == 0
    # with a shorter patience the same system stalls long enough to open it
    opened = packing.run(two_types(1e-3, "area", 0.65, patience=20))
    stage = opened.config["run"]["stages"][-1]
    assert 0 < stage["radius_aid_steps"] < stage["steps"]
    assert not np.array_equal(opened.radius, plain.radius)


def test_cli_summary_line_says_how_long_the_aid_was_open(tmp_path):
    import subprocess
    import sys

    import yaml
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(
        {"packing": two_types(1e-3, "area", 0.65, patience=20)}))
    proc = subprocess.run([sys.executable, "-m", "packing", str(tmp_path / "c.yaml"), "-o",
                           str(tmp_path / "p.h5")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    p = packing.read(tmp_path / "p.h5")
    open_steps = p.config["run"]["stages"][-1]["radius_aid_steps"]
    summary = proc.stderr.strip().splitlines()[-1]
    assert open_steps > 0
    assert summary.endswith(f"; radius aid open {open_steps} of {p.steps} steps")
