"""Config validation: defaults, round trip, counts, and the promised error messages."""
import copy
import json

import pytest

from packing import PackingConfig, load_config
from pipeline_common import ConfigError, InputFileError

BASE = {"box": [100, 100, 100], "seed": 3,
        "types": {"grains": {"count": 10, "radius": 10.0, "sigma_max": 0.05},
                  "fines": {"count": 100, "radius": {"law": "uniform", "min": 1, "max": 2}}}}


def with_changes(**changes):
    cfg = copy.deepcopy(BASE)
    cfg.update(changes)
    return cfg


def test_defaults_and_round_trip():
    cfg = PackingConfig.from_mapping(BASE)
    assert cfg.walls == (False, False, False) and list(cfg.periodic) == [True] * 3
    assert [s.name for s in cfg.protocol] == ["main"]
    assert cfg.protocol[0].sigma_max == (0.05, 0.01)
    assert list(cfg.counts()) == [10, 100]
    again = PackingConfig.from_mapping(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


def test_fractions_and_totals():
    types = {"a": {"fraction": 0.3, "radius": 1.0}, "b": {"fraction": 0.7, "radius": 2.0}}
    assert list(PackingConfig.from_mapping(with_changes(types=types, n=11)).counts()) == [3, 8]
    dense = PackingConfig.from_mapping(with_changes(types=types, number_density=1e-3))
    assert dense.counts().sum() == 1000
    solid = PackingConfig.from_mapping(with_changes(types=types, solid_fraction=0.5))
    volume = solid.counts() @ [4 / 3 * 3.14159265 * 1, 4 / 3 * 3.14159265 * 8]
    assert volume / 1e6 == pytest.approx(0.5, rel=1e-3)


def test_stage_overrides():
    cfg = PackingConfig.from_mapping(with_changes(
        engine={"max_steps": 500},
        protocol=[{"name": "a", "sigma_max": {"fines": 0.2}}, {"name": "b", "max_steps": 7}]))
    a, b = cfg.protocol
    assert a.sigma_max == (0.05, 0.2) and a.params.max_steps == 500
    assert b.params.max_steps == 7 and b.sigma_max == (0.05, 0.01)


def test_protocol_keys_resolve_per_type():
    cfg = PackingConfig.from_mapping(with_changes(walls=["z"], protocol=[
        {"name": "frame", "until": "settled", "gravity": [0, 0, -0.5],
         "gravity_types": ["grains"]},
        {"name": "clog", "insert": {"fines": {"count": 60, "tolerance": 0.1,
                                              "region": {"z": [0.5, 1.0]}}},
         "freeze": ["grains"], "attach_to": {"fines": ["grains"]}},
        {"name": "more", "insert": ["fines"],
         "compaction": {"mode": "box", "target_solid_fraction": 0.4, "axes": ["z"]}}]))
    frame, clog, more = cfg.protocol
    assert frame.gravity == (0.0, 0.0, -0.5) and frame.gravity_types == (True, False)
    assert frame.params.until == "settled" and frame.insert == () and frame.mobile == (True,
                                                                                       True)
    assert clog.mobile == (False, True) and clog.gravity_types == (True, True)
    assert clog.attach_to == ((False, False), (True, False))
    assert clog.insert[0].region == ((0.0, 1.0), (0.0, 1.0), (0.5, 1.0))
    assert frame.attach_to == ((False, False), (False, False))
    assert [(b.type, b.count, b.tolerance) for b in clog.insert] == [(1, 60, 0.1)]
    assert [(b.type, b.count, b.tolerance) for b in more.insert] == [(1, 40, None)]
    assert more.compaction.axes == (False, False, True) and more.compaction.rate == 1e-4
    assert more.mobile == (True, True)  # freezing is per stage
    again = PackingConfig.from_mapping(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


def test_spec_example_protocol_is_valid():
    """A protocol stage spells presence with ``types`` and frozen types with ``freeze``."""
    cfg = PackingConfig.from_mapping(with_changes(protocol=[
        {"name": "framework", "types": ["grains"], "until": "converged", "max_steps": 20000},
        {"name": "clogging", "insert": ["fines"], "freeze": ["grains"],
         "until": "converged"}]))
    assert cfg.protocol[1].insert[0].count == 100 and cfg.protocol[1].mobile == (False, True)


def test_walls_by_axis_name():
    assert PackingConfig.from_mapping(with_changes(walls=["z"])).walls == (False, False, True)


@pytest.mark.parametrize("changes, key, words", [
    ({"colour": 1}, "packing.colour", "allowed keys"),
    ({"box": [1, 2]}, "packing.box", "three positive"),
    ({"box": [1, -2, 3]}, "packing.box[1]", "> 0"),
    ({"walls": ["w"]}, "packing.walls", "axis names"),
    ({"seed": -1}, "packing.seed", ">= 0"),
    ({"n": 100}, "packing.n", "every type gives a count"),
    ({"types": {}}, "packing.types", "non-empty"),
    ({"types": {"a": {"radius": 1.0}}}, "packing.types.a.count", "exactly one of"),
    ({"types": {"a": {"count": 1, "radius": 1.0, "sigma_max": 1.5}}},
     "packing.types.a.sigma_max", "<= 0.999"),
    ({"types": {"a": {"count": 1, "radius": 1.0, "mass": "heavy"}}}, "packing.types.a.mass",
     "one of"),
    ({"types": {"a": {"fraction": 0.5, "radius": 1.0}}, "n": 10}, "packing.types",
     "summing to 1"),
    ({"types": {"a": {"fraction": 1.0, "radius": 1.0}}}, "packing.n", "exactly one of n"),
    ({"engine": {"dt": 0}}, "packing.engine.dt", "> 0"),
    ({"engine": {"until": "forever"}}, "packing.engine.until", "one of"),
    ({"engine": {"force_law": "lj"}}, "packing.engine.force_law", "linear"),
    ({"neighbour": {"grid": "tree"}}, "packing.neighbour.grid", "hierarchical"),
    ({"protocol": [{"name": "a"}, {"name": "a"}]}, "packing.protocol[1].name", "unique"),
    ({"protocol": [{"sigma_max": {"sand": 0.1}}]}, "packing.protocol[0].sigma_max.sand",
     "allowed keys"),
    ({"protocol": [{"colour": 1}]}, "packing.protocol[0].colour", "allowed keys"),
    ({"protocol": [{"": None, 0: None}]}, "packing.protocol[0].", "allowed keys"),
    ({"protocol": [{"gravity": [0, 0, -1]}]}, "packing.protocol[0].gravity[2]", "periodic"),
    ({"walls": ["z"], "protocol": [{"gravity": [0, -1]}]}, "packing.protocol[0].gravity",
     "three accelerations"),
    ({"protocol": [{"gravity_types": ["sand"]}]}, "packing.protocol[0].gravity_types",
     "type names"),
    ({"protocol": [{"mobile": {"grains": 0}}]}, "packing.protocol[0].mobile.grains",
     "true or false"),
    ({"protocol": [{"freeze": ["grains"], "mobile": {"grains": True}}]},
     "packing.protocol[0].freeze", "mobile: true"),
    ({"protocol": [{"insert": ["sand"]}]}, "packing.protocol[0].insert", "type names"),
    ({"protocol": [{"insert": {"fines": {"count": 101}}}]},
     "packing.protocol[0].insert.fines.count", "summing to the type's 100"),
    ({"protocol": [{"name": "a", "insert": {"fines": {"count": 10}}}, {"name": "b"}]},
     "packing.protocol[0].insert.fines.count", "summing to the type's 100"),
    ({"protocol": [{"name": "a", "insert": ["fines"]}, {"name": "b", "insert": ["fines"]}]},
     "packing.protocol[1].insert.fines.count", "only one insert batch"),
    ({"protocol": [{"name": "a"}, {"name": "b", "insert": ["grains", "fines"]}]},
     "packing.protocol[0].insert", "at least one sphere present"),
    ({"protocol": [{"insert": {"fines": {"region": {"z": [0.5, 0.2]}}}}]},
     "packing.protocol[0].insert.fines.region.z", "0 <= lo < hi <= 1"),
    ({"protocol": [{"insert": {"fines": {"region": {"w": [0, 1]}}}}]},
     "packing.protocol[0].insert.fines.region.w", "allowed keys"),
    ({"protocol": [{"insert": {"fines": {"region": {"x": [0, 2]}}}}]},
     "packing.protocol[0].insert.fines.region.x", "0 <= lo < hi <= 1"),
    ({"protocol": [{"name": "a", "types": ["grains", "fines"]},
                   {"name": "b", "insert": ["fines"]}]},
     "packing.protocol[0].types", "the types present in this stage, ['grains']"),
    ({"protocol": [{"insert": {"fines": {"attempts": 0}}}]},
     "packing.protocol[0].insert.fines.attempts", ">= 1"),
    ({"protocol": [{"compaction": {"mode": "radii"}}]},
     "packing.protocol[0].compaction.target_solid_fraction", "required"),
    ({"protocol": [{"compaction": {"mode": "squeeze", "target_solid_fraction": 0.5}}]},
     "packing.protocol[0].compaction.mode", "one of"),
    ({"protocol": [{"compaction": {"target_solid_fraction": 1.5}}]},
     "packing.protocol[0].compaction.target_solid_fraction", "<= 1"),
    ({"protocol": [{"compaction": {"target_solid_fraction": 0.5, "axes": ["z"]}}]},
     "packing.protocol[0].compaction.axes", "mode: box"),
    ({"protocol": [{"until": "settled", "settle_speed": 0}]},
     "packing.protocol[0].settle_speed", "> 0"),
    ({"checkpoint_every": -5}, "packing.checkpoint_every", ">= 0"),
    ({"protocol": [{"attach_to": {"fines": "grains"}}]}, "packing.protocol[0].attach_to.fines",
     "list of type names"),
    ({"protocol": [{"attach_to": {"sand": ["grains"]}}]}, "packing.protocol[0].attach_to.sand",
     "allowed keys"),
    ({"neighbour": {"skin": 0.5}, "engine": {"attraction_range": 0.6}},
     "packing.engine.attraction_range", "at most the Verlet skin (packing.neighbour.skin = 0.5"),
    ({"neighbour": {"skin": 0.5}, "protocol": [{"name": "a"}, {"name": "b",
                                                                "attraction_range": 2.0}]},
     "packing.protocol[1].attraction_range", "raise packing.neighbour.skin"),
])
def test_bad_config_names_key_value_and_allowed(changes, key, words):
    with pytest.raises(ConfigError) as err:
        PackingConfig.from_mapping(with_changes(**changes))
    assert err.value.key == key
    assert words in str(err.value)


def test_attraction_up_to_the_skin_is_allowed_and_a_derived_skin_is_checked_at_the_start():
    """A range equal to the skin passes; with the default skin (0.3 × the median drawn
    radius, known once radii are drawn) the run refuses a longer range before any step."""
    from packing import run
    PackingConfig.from_mapping(with_changes(neighbour={"skin": 0.5},
                                            engine={"attraction_range": 0.5}))
    cfg = PackingConfig.from_mapping(with_changes(engine={"attraction_range": 5.0}))
    with pytest.raises(ConfigError) as err:
        run(cfg)
    assert err.value.key == "packing.engine.attraction_range"
    assert "packing.neighbour.skin: null, so 0.3 × the median drawn radius" in str(err.value)


def test_load_study_file_and_section(tmp_path):
    import yaml
    (tmp_path / "study.yaml").write_text(yaml.safe_dump({"study": "x", "packing": BASE}, sort_keys=False))
    (tmp_path / "section.json").write_text(json.dumps(BASE))
    assert load_config(tmp_path / "study.yaml") == load_config(tmp_path / "section.json")
    (tmp_path / "bad.yaml").write_text("packing: [unclosed")
    with pytest.raises(InputFileError, match="not valid YAML"):
        load_config(tmp_path / "bad.yaml")


def test_default_example_is_valid():
    from pathlib import Path
    cfg = load_config(Path(__file__).parents[2] / "config/examples/default_packing.yaml")
    radii = [t.radius for t in cfg.types]
    assert max(r.r_max for r in radii) / min(r.r_min for r in radii) >= 10


# ----------------------------------------------------------------------------- impossible packings
def _nominal_fraction(cfg):
    """Σ count · E[V] / V_box, computed here from the laws' own sampling (independent of
    mean_volume's quadrature)."""
    import numpy as np
    rng = np.random.default_rng(0)
    volume = sum(int(c) * float(np.mean(4 / 3 * np.pi * t.radius.sample(rng, 200_000) ** 3))
                 for c, t in zip(cfg.counts(), cfg.types))
    return volume / float(np.prod(cfg.box))


@pytest.mark.parametrize("sigma, bound", [(0.01, 0.0), (0.05, 0.0), (0.05, 0.05)])
def test_sphere_volume_is_refused_exactly_above_what_the_overlap_limits_allow(sigma, bound):
    """The limit is 1 / ((1 − σ_max)(1 − radius_bound))³: a count just below is accepted,
    just above refused, with the nominal fraction in the message."""
    limit = 1.0 / ((1.0 - sigma) * (1.0 - bound)) ** 3
    one = 4 / 3 * 3.141592653589793 * 5.0 ** 3 / 100 ** 3  # fraction of one r = 5 sphere
    below, above = int(limit / one) - 2, int(limit / one) + 2

    def config(count):
        return with_changes(types={"g": {"count": count, "radius": 5.0, "sigma_max": sigma}},
                            engine={"radius_bound": bound})
    accepted = PackingConfig.from_mapping(config(below))
    assert _nominal_fraction(accepted) < limit
    with pytest.raises(ConfigError) as err:
        PackingConfig.from_mapping(config(above))
    assert err.value.key == "packing.types" and err.value.value == {"g": above}
    assert f"would be {above * one:.3g}" in str(err.value) and f"= {limit:.3g}" in str(err.value)


def test_the_incident_of_six_times_the_box_is_refused_and_insert_stages_count_their_spheres():
    crowded = with_changes(types={"grains": {"count": 300, "radius": 20.0}})  # Σ V / V_box ≈ 10
    with pytest.raises(ConfigError, match="nominal solid fraction"):
        PackingConfig.from_mapping(crowded)
    inserted = with_changes(types={"grains": {"count": 10, "radius": 10.0},
                                   "fines": {"count": 300_000, "radius": 1.0}},
                            protocol=[{"name": "a"}, {"name": "b", "insert": ["fines"]}])
    with pytest.raises(ConfigError) as err:
        PackingConfig.from_mapping(inserted)
    assert err.value.key == "packing.protocol[1].insert" and "stage 'b'" in str(err.value)


def test_compaction_protocols_that_grow_or_shrink_keep_working():
    """A compaction sets the nominal fraction to its target: growing from a loose start and
    shrinking an over-full start back into the window both pass."""
    grow = with_changes(protocol=[{"compaction": {"target_solid_fraction": 0.6}}])
    PackingConfig.from_mapping(grow)
    over_full = with_changes(types={"g": {"count": 2300, "radius": 5.0, "sigma_max": 0.05}},
                             protocol=[{"name": "loose", "until": "max_steps", "max_steps": 10,
                                        "sigma_max": {"g": 0.5}},
                                       {"name": "shrink", "compaction": {
                                           "target_solid_fraction": 0.6}}])
    cfg = PackingConfig.from_mapping(over_full)
    assert _nominal_fraction(cfg) > 1.0 / 0.95 ** 3  # above the stage-2 limit before compaction


@pytest.mark.parametrize("changes, key, words", [
    ({"types": {"g": {"count": 5, "radius": 3.0, "sigma_max": 0.0}}},
     "packing.types.g.sigma_max", "contact_tolerance > 0"),
    ({"types": {"g": {"count": 5, "radius": 3.0}},
      "protocol": [{"sigma_max": {"g": 0.0}}]}, "packing.protocol[0].sigma_max.g",
     "exactly zero overlap"),
    ({"types": {"g": {"count": 5, "radius": 30.0}}}, "packing.box[0]",
     "more than twice the largest interaction range"),
    ({"walls": ["z"], "box": [300, 300, 50], "types": {"g": {"count": 5, "radius": 30.0}}},
     "packing.box[2]", "largest diameter between the walls on axis z"),
    ({"protocol": [{"name": "a", "insert": []}, {"name": "b", "insert": ["fines", "fines"]}]},
     "packing.protocol[1].insert", "each at most once"),
])
def test_impossible_packings_are_refused(changes, key, words):
    with pytest.raises(ConfigError) as err:
        PackingConfig.from_mapping(with_changes(**changes))
    assert err.value.key == key
    assert words in str(err.value)


def test_zero_sigma_max_is_allowed_with_a_contact_tolerance_or_without_required_contact():
    PackingConfig.from_mapping(with_changes(types={"g": {"count": 5, "radius": 3.0,
                                                         "sigma_max": 0.0}},
                                            engine={"contact_tolerance": 0.01}))
    PackingConfig.from_mapping(with_changes(types={"g": {"count": 5, "radius": 3.0,
                                                         "sigma_max": 0.0,
                                                         "require_contact": False}}))


def test_accept_unconverged_defaults_to_false_and_round_trips():
    assert PackingConfig.from_mapping(BASE).accept_unconverged is False
    cfg = PackingConfig.from_mapping(with_changes(accept_unconverged=True))
    assert PackingConfig.from_mapping(cfg.to_dict()).accept_unconverged is True
    with pytest.raises(ConfigError, match="packing.accept_unconverged: got 'yes'"):
        PackingConfig.from_mapping(with_changes(accept_unconverged="yes"))


def test_a_key_given_twice_in_the_file_is_refused_with_line_and_key(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text("packing:\n  box: [100, 100, 100]\n  types:\n"
                    "    g: {count: 150, radius: 2.0}\n    g: {count: 5, radius: 2.0}\n")
    with pytest.raises(InputFileError) as err:
        load_config(path)
    assert str(err.value).startswith(f"{path}:5: the key 'g' (packing.types.g) is given twice")
    (tmp_path / "section.json").write_text('{"box": [100, 100, 100],\n "seed": 1,\n "seed": 2}')
    with pytest.raises(InputFileError, match=r"section.json:3: the key 'seed' is given twice"):
        load_config(tmp_path / "section.json")
