"""Protocol stages of the ``packing:`` section: the engine parameters a stage may override
(:class:`EngineParams`), insert batches, compaction, and the parsing of the ``protocol``
list into :class:`StageConfig` objects (see ``docs/packing.md``, Protocol).

Every error is a :class:`pipeline_common.ConfigError` naming the dotted key
(``packing.protocol[i]...`` or ``packing.engine...``), the value and what is allowed."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pipeline_common import ConfigError
from pipeline_common.validate import AXES

from ._kernels import FORCE_LAWS
from ._validate import boolean, check_keys, choice, number

UNTIL = ("converged", "max_steps", "settled")
COMPACTION_MODES = ("radii", "box")


@dataclass(frozen=True)
class EngineParams:
    """Integrator, termination and convergence aids: the parameters a stage may override.

    Attributes
    ----------
    max_steps : int
        Step limit of a stage.
    until : {"converged", "max_steps", "settled"}
        ``converged``: stop at convergence, at the step limit or on stagnation;
        ``max_steps``: always run ``max_steps`` steps; ``settled``: stop when the moving
        spheres have come to rest (see ``settle_speed``) or at the step limit (for stages
        with gravity, where a bed compressed by its weight need not meet the window).
    dt : float or None
        Time step; ``None`` derives ``0.1·sqrt(m_min / k_max)`` (stable for ~12 contacts).
    damping : float or None
        Viscous damping rate γ (1/time, force −γ m v); ``None`` derives
        ``0.5·sqrt(k_max / m_min)``.
    max_displacement : float
        Displacement cap per step, as a fraction of the skin (keeps Verlet lists valid).
    force_law : str
        Pair force law, one of ``packing._kernels.FORCE_LAWS`` (``linear``, ``hertz``).
    attraction_range : float or None
        µm; an isolated sphere is pulled toward its nearest partner if the surface gap is
        below this; ``None`` means the skin.
    random_force : float
        Random forces on unconverged spheres that feel no force (isolated beyond the
        attraction range): a force in a random direction, kept until the sphere feels a
        force again, whose terminal speed is this fraction of the displacement cap per step
        (a directed search for partners); 0 disables.
    stagnation_window : int
        Stop when the converged fraction has not improved for this many steps; 0 disables.
    stagnation_tolerance : float
        Minimum improvement of the converged fraction that counts as progress.
    freeze_after : int
        Freeze a sphere after this many consecutive converged steps (unfrozen when it feels
        a force again); 0 disables.
    radius_rate : float
        Largest relative shrink per step of a stuck sphere (its own overlap beyond σ_max has
        stopped decreasing, e.g. a fine wedged between two grains), while the stage's
        converged fraction is stalled; its type gets the volume back. 0 disables.
    radius_patience : int
        Least steps a sphere's own violation, and the stage's converged fraction, must have
        stalled before a radius may shrink.
    radius_bound : float
        Maximal relative change of any radius from its drawn value.
    contact_tolerance : float
        A pair with σ_ij > −contact_tolerance counts as touching (σ_max = 0 needs > 0).
    window_push : float
        A violated pair is pushed by its violation plus this fraction of the window width
        (σ_max + contact_tolerance)·ℓ, so it comes to rest strictly inside the window.
    history_every : int
        Record diagnostics every this many steps.
    settle_speed : float
        ``until: settled`` ends the stage once the mass-weighted RMS displacement per step of
        the moving spheres is below this fraction of a reference step: the damped free-fall
        step |g|·dt/γ in a stage with gravity (or the displacement cap if smaller), else the
        displacement cap.
    """

    max_steps: int = 100_000
    until: str = "converged"
    dt: float | None = None
    damping: float | None = None
    max_displacement: float = 0.1
    force_law: str = "linear"
    attraction_range: float | None = None
    random_force: float = 0.5
    stagnation_window: int = 5000
    stagnation_tolerance: float = 0.0
    freeze_after: int = 0
    radius_rate: float = 0.0
    radius_patience: int = 1000
    radius_bound: float = 0.0
    contact_tolerance: float = 0.0
    window_push: float = 0.2
    history_every: int = 10
    settle_speed: float = 1e-3

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def engine_from_mapping(prefix, mapping, base: EngineParams, extra_keys=()):
    names = [f.name for f in dataclasses.fields(EngineParams)]
    check_keys(prefix, mapping, (*names, *extra_keys))
    given = {k: v for k, v in mapping.items() if k in names}
    p = dataclasses.replace(base, **given)
    return EngineParams(
        max_steps=number(f"{prefix}.max_steps", p.max_steps, minimum=1, integer=True),
        until=choice(f"{prefix}.until", p.until, UNTIL),
        dt=number(f"{prefix}.dt", p.dt, minimum=0, strict_min=True, optional=True),
        damping=number(f"{prefix}.damping", p.damping, minimum=0, optional=True),
        max_displacement=number(f"{prefix}.max_displacement", p.max_displacement, minimum=0,
                                strict_min=True, maximum=0.5),
        force_law=choice(f"{prefix}.force_law", p.force_law, FORCE_LAWS),
        attraction_range=number(f"{prefix}.attraction_range", p.attraction_range, minimum=0,
                                optional=True),
        random_force=number(f"{prefix}.random_force", p.random_force, minimum=0, maximum=1),
        stagnation_window=number(f"{prefix}.stagnation_window", p.stagnation_window, minimum=0,
                                 integer=True),
        stagnation_tolerance=number(f"{prefix}.stagnation_tolerance", p.stagnation_tolerance,
                                    minimum=0, maximum=1),
        freeze_after=number(f"{prefix}.freeze_after", p.freeze_after, minimum=0, integer=True),
        radius_rate=number(f"{prefix}.radius_rate", p.radius_rate, minimum=0, maximum=0.1),
        radius_patience=number(f"{prefix}.radius_patience", p.radius_patience, minimum=0,
                               integer=True),
        radius_bound=number(f"{prefix}.radius_bound", p.radius_bound, minimum=0, maximum=0.5),
        contact_tolerance=number(f"{prefix}.contact_tolerance", p.contact_tolerance, minimum=0,
                                 maximum=0.5),
        window_push=number(f"{prefix}.window_push", p.window_push, minimum=0, maximum=1),
        history_every=number(f"{prefix}.history_every", p.history_every, minimum=1,
                             integer=True),
        settle_speed=number(f"{prefix}.settle_speed", p.settle_speed, minimum=0,
                            strict_min=True, maximum=1),
    )


@dataclass(frozen=True)
class InsertConfig:
    """Spheres of one type placed into the pore space at the start of a stage.

    Attributes
    ----------
    type : int
        Type index (into ``PackingConfig.types``).
    count : int
        Number of spheres inserted (resolved: a batch without a count takes what the type's
        other batches leave).
    tolerance : float or None
        Largest overlap σ (over the smaller diameter) accepted at placement with a sphere or
        wall already there; ``None`` means the type's σ_max in this stage.
    attempts : int
        Rounds of random placement: each round draws new positions for the spheres not yet
        placed and keeps those that fit; a :class:`pipeline_common.ConfigError` after this
        many rounds if some are left.
    region : tuple of (float, float)
        Per axis x, y, z, the slab [lo, hi] of the box (as fractions of its edge) that the
        centres are drawn in.
    """

    type: int
    count: int
    tolerance: float | None = None
    attempts: int = 200
    region: tuple = ((0.0, 1.0),) * 3

    def to_dict(self) -> dict:
        return {"count": self.count, "tolerance": self.tolerance, "attempts": self.attempts,
                "region": {axis: list(span) for axis, span in zip(AXES, self.region)}}


@dataclass(frozen=True)
class CompactionConfig:
    """Compaction toward a target solid fraction at the start of a stage, then relaxation.

    Attributes
    ----------
    mode : {"radii", "box"}
        ``radii``: every radius grows by one uniform factor; ``box``: the box shrinks
        affinely (positions scaled with it) along ``axes``.
    target_solid_fraction : float or "max"
        Nominal solid fraction Σ V_i / V_box (overlaps counted twice) to reach; ``max``:
        the densest converged packing (relax, then compact by ``increment`` and relax again
        while the relaxation converges; after a failed one go back to the densest converged
        state and retry with half the increment, ``refinements`` times).
    rate : float
        Relative change per step of the radii (``radii``) or of the box edges (``box``).
    axes : tuple of bool
        Axes the box shrinks along (``box`` mode); x, y, z.
    increment : float
        ``max`` only: relative solid-fraction increase of one compaction.
    refinements : int
        ``max`` only: how many times a failed compaction is retried with half the increment.
    """

    mode: str
    target_solid_fraction: float | str
    rate: float = 1e-4
    axes: tuple = (True, True, True)
    increment: float = 0.02
    refinements: int = 3

    @property
    def densest(self) -> bool:
        """Whether the target is the densest converged packing (``max``)."""
        return self.target_solid_fraction == "max"

    def to_dict(self) -> dict:
        out = {"mode": self.mode, "target_solid_fraction": self.target_solid_fraction,
               "rate": self.rate, "axes": [a for a, on in zip(AXES, self.axes) if on]}
        if self.densest:
            out.update(increment=self.increment, refinements=self.refinements)
        return out


_STAGE_KEYS = ("name", "sigma_max", "k", "gravity", "gravity_types", "mobile", "freeze",
               "insert", "compaction", "attach_to", "types")


@dataclass(frozen=True)
class StageConfig:
    """One protocol stage, fully resolved.

    Attributes
    ----------
    name : str
        Stage name (``/history/<name>/`` in the output).
    params : EngineParams
        The packing-wide ``engine`` defaults with this stage's overrides applied.
    sigma_max, k : tuple of float
        Per type (in the order of ``PackingConfig.types``).
    mobile : tuple of bool
        Per type: whether the integrator moves its spheres in this stage.
    gravity : tuple of float
        Acceleration vector (µm per time unit²) on the types in ``gravity_types``.
    gravity_types : tuple of bool
        Per type: whether it feels gravity.
    insert : tuple of InsertConfig
        Spheres placed into the pore space at the stage start.
    compaction : CompactionConfig or None
        Growth of the radii or shrink of the box toward a target solid fraction.
    attach_to : tuple of tuple of bool
        ``attach_to[t][u]``: a sphere of type t counts as converged only when it touches a
        sphere of some type u with this flag (rows of False: no such requirement).
    """

    name: str
    params: EngineParams
    sigma_max: tuple
    k: tuple
    mobile: tuple = ()
    gravity: tuple = (0.0, 0.0, 0.0)
    gravity_types: tuple = ()
    insert: tuple = ()
    compaction: CompactionConfig | None = None
    attach_to: tuple = ()

    def to_dict(self, type_names) -> dict:
        out = {"name": self.name, **self.params.to_dict()}
        out["sigma_max"] = dict(zip(type_names, self.sigma_max))
        out["k"] = dict(zip(type_names, self.k))
        out["mobile"] = dict(zip(type_names, self.mobile))
        out["gravity"] = list(self.gravity)
        out["gravity_types"] = [n for n, on in zip(type_names, self.gravity_types) if on]
        out["insert"] = {type_names[b.type]: b.to_dict() for b in self.insert}
        out["compaction"] = None if self.compaction is None else self.compaction.to_dict()
        out["attach_to"] = {name: [u for u, on in zip(type_names, row) if on]
                            for name, row in zip(type_names, self.attach_to) if any(row)}
        return out


def _per_type(prefix, mapping, types, attribute, **limits):
    values = {t.name: getattr(t, attribute) for t in types}
    if mapping is None:
        return tuple(values.values())
    check_keys(prefix, mapping, values)
    for name, value in mapping.items():
        values[name] = number(f"{prefix}.{name}", value, **limits)
    return tuple(values.values())


def _type_names_list(key, value, names, default):
    """A list of type names as per-type booleans (``default`` if ``value`` is None)."""
    if value is None:
        return default
    if not isinstance(value, (list, tuple)) or any(v not in names for v in value):
        raise ConfigError(key, value, f"a list of type names from {list(names)}")
    return tuple(name in value for name in names)


def _axes_list(key, value):
    if not isinstance(value, (list, tuple)) or not value or any(v not in AXES for v in value):
        raise ConfigError(key, value, "a non-empty list of axis names from ['x', 'y', 'z']")
    return tuple(axis in value for axis in AXES)


def _mobile(prefix, mapping, types):
    mobile = {t.name: t.mobile for t in types}
    given = mapping.get("mobile")
    if given is not None:
        check_keys(f"{prefix}.mobile", given, mobile)
        for name, value in given.items():
            mobile[name] = boolean(f"{prefix}.mobile.{name}", value)
    frozen = _type_names_list(f"{prefix}.freeze", mapping.get("freeze"), list(mobile),
                              (False,) * len(types))
    for (name, value), freeze in zip(list(mobile.items()), frozen):
        if freeze and given is not None and given.get(name) is True:
            raise ConfigError(f"{prefix}.freeze", mapping["freeze"],
                              f"types not set mobile: true in {prefix}.mobile ({name} is)")
        mobile[name] = value and not freeze
    return tuple(mobile.values())


def _attach_to(prefix, value, names):
    """Per type, the types it must touch to count as converged (T × T booleans)."""
    rows = {name: (False,) * len(names) for name in names}
    if value is not None:
        check_keys(f"{prefix}.attach_to", value, names)
        for name, partners in value.items():
            rows[name] = _type_names_list(f"{prefix}.attach_to.{name}", partners, names,
                                          (False,) * len(names))
    return tuple(rows.values())


def _gravity(prefix, value, walls):
    if value is None:
        return (0.0, 0.0, 0.0)
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(f"{prefix}.gravity", value,
                          "three accelerations (x, y, z) in µm per time unit²")
    gravity = tuple(number(f"{prefix}.gravity[{a}]", v) for a, v in enumerate(value))
    for axis, (g, wall) in enumerate(zip(gravity, walls)):
        if g != 0 and not wall:
            raise ConfigError(f"{prefix}.gravity[{axis}]", g,
                              f"0 on a periodic axis (spheres would fall forever); put walls "
                              f"on axis {AXES[axis]} (packing.walls) to sediment along it")
    return gravity


def _inserts(prefix, value, types):
    """Insert batches of a stage as ``{type name: mapping}`` (counts not yet resolved)."""
    names = [t.name for t in types]
    if value is None:
        return {}
    if isinstance(value, (list, tuple)):
        if any(v not in names for v in value) or len(set(value)) != len(value):
            raise ConfigError(f"{prefix}.insert", value,
                              f"a list of type names from {names}, each at most once, or a "
                              "mapping type -> {count, tolerance, attempts, region}")
        value = {v: {} for v in value}
    check_keys(f"{prefix}.insert", value, names)
    batches = {}
    for name, spec in value.items():
        key = f"{prefix}.insert.{name}"
        spec = {} if spec is None else spec
        check_keys(key, spec, ("count", "tolerance", "attempts", "region"))
        batches[name] = {
            "count": number(f"{key}.count", spec.get("count"), minimum=0, integer=True,
                            optional=True),
            "tolerance": number(f"{key}.tolerance", spec.get("tolerance"), minimum=0,
                                maximum=0.999, optional=True),
            "attempts": number(f"{key}.attempts", spec.get("attempts", 200), minimum=1,
                               integer=True),
            "region": _region(f"{key}.region", spec.get("region")),
        }
    return batches


def _region(key, value):
    """``{axis: [lo, hi]}`` fractions of the box edges (axes not named: the whole edge)."""
    region = {axis: (0.0, 1.0) for axis in AXES}
    if value is None:
        return tuple(region.values())
    check_keys(key, value, AXES)
    for axis, span in value.items():
        if not isinstance(span, (list, tuple)) or len(span) != 2:
            raise ConfigError(f"{key}.{axis}", span, "[lo, hi], fractions of the box edge")
        lo, hi = (number(f"{key}.{axis}", v, minimum=0, maximum=1,
                         allowed="[lo, hi] with 0 <= lo < hi <= 1") for v in span)
        if lo >= hi:
            raise ConfigError(f"{key}.{axis}", span, "[lo, hi] with 0 <= lo < hi <= 1")
        region[axis] = (lo, hi)
    return tuple(region.values())


def _check_present(index, value, present_types):
    """The optional stage key ``types`` must name exactly the types present.

    See ``docs/packing.md``, Protocol.
    """
    if value is None:
        return
    if not isinstance(value, (list, tuple)) or sorted(map(str, value)) != sorted(
            set(present_types)) or len(value) != len(set(present_types)):
        raise ConfigError(f"packing.protocol[{index}].types", value,
                          f"the types present in this stage, {sorted(set(present_types))} "
                          "(presence follows insert: a type named in some stage's insert is "
                          "absent before that stage; this key only checks it)")


def _resolve_insert_counts(batches_per_stage, types, counts):
    """Per stage, the InsertConfig tuple: a batch without a count takes the rest of its type."""
    resolved = [[] for _ in batches_per_stage]
    for t_index, t in enumerate(types):
        stages = [i for i, batches in enumerate(batches_per_stage) if t.name in batches]
        if not stages:
            continue
        given = [batches_per_stage[i][t.name]["count"] for i in stages]
        open_batches = [i for i, c in zip(stages, given) if c is None]
        fixed = sum(c for c in given if c is not None)

        def key_of(stage_index, name=t.name):
            return f"packing.protocol[{stage_index}].insert.{name}.count"

        if len(open_batches) > 1:
            raise ConfigError(key_of(open_batches[1]), None,
                              f"a count: only one insert batch of {t.name} may take the rest")
        rest = int(counts[t_index]) - fixed
        if rest < 0 or (rest > 0 and not open_batches):
            last = stages[-1]
            raise ConfigError(key_of(last), batches_per_stage[last][t.name]["count"],
                              f"counts of the {t.name} insert batches summing to the type's "
                              f"{int(counts[t_index])} spheres (they sum to {fixed})")
        for i in stages:
            spec = batches_per_stage[i][t.name]
            count = spec["count"] if spec["count"] is not None else rest
            resolved[i].append(InsertConfig(type=t_index, count=count,
                                            tolerance=spec["tolerance"],
                                            attempts=spec["attempts"], region=spec["region"]))
    return [tuple(r) for r in resolved]


def _compaction(prefix, value):
    if value is None:
        return None
    key = f"{prefix}.compaction"
    check_keys(key, value, ("mode", "target_solid_fraction", "rate", "axes", "increment",
                            "refinements"))
    if "target_solid_fraction" not in value:
        raise ConfigError(f"{key}.target_solid_fraction", None,
                          "a nominal solid fraction in (0, 1] or max (required)")
    mode = choice(f"{key}.mode", value.get("mode", "radii"), COMPACTION_MODES)
    axes = value.get("axes")
    if axes is not None and mode != "box":
        raise ConfigError(f"{key}.axes", axes, "only with mode: box")
    target = value["target_solid_fraction"]
    densest = target == "max"
    if isinstance(target, str) and not densest:
        raise ConfigError(f"{key}.target_solid_fraction", target,
                          "a nominal solid fraction in (0, 1] or max")
    for name in ("increment", "refinements"):
        if name in value and not densest:
            raise ConfigError(f"{key}.{name}", value[name], "only with target_solid_fraction: max")
    return CompactionConfig(
        mode=mode,
        target_solid_fraction=target if densest else number(
            f"{key}.target_solid_fraction", target, minimum=0, strict_min=True, maximum=1),
        rate=number(f"{key}.rate", value.get("rate", 1e-4), minimum=0, strict_min=True,
                    maximum=0.01),
        axes=_axes_list(f"{key}.axes", axes) if axes is not None else (True, True, True),
        increment=number(f"{key}.increment", value.get("increment", 0.02), minimum=0,
                         strict_min=True, maximum=0.5),
        refinements=number(f"{key}.refinements", value.get("refinements", 3), minimum=0,
                           maximum=20, integer=True))


def _stage_from_mapping(index, mapping, engine, types, walls):
    """A stage without its insert batches (resolved later, across stages)."""
    prefix = f"packing.protocol[{index}]"
    check_keys(prefix, mapping, (*[f.name for f in dataclasses.fields(EngineParams)],
                                 *_STAGE_KEYS))
    name = mapping.get("name", f"stage{index}")
    if not isinstance(name, str) or not name or "/" in name:
        raise ConfigError(f"{prefix}.name", name, "a non-empty string without '/'")
    names = [t.name for t in types]
    params = engine_from_mapping(prefix, mapping, engine, _STAGE_KEYS)
    compaction = _compaction(prefix, mapping.get("compaction"))
    if compaction is not None and compaction.densest and (
            params.until != "converged" or params.stagnation_window == 0):
        raise ConfigError(f"{prefix}.compaction.target_solid_fraction", "max",
                          f"a stage with until: converged and stagnation_window > 0 (a "
                          f"relaxation that stops converging ends by stagnation; this stage "
                          f"has until: {params.until}, stagnation_window: "
                          f"{params.stagnation_window})")
    return StageConfig(
        name=name,
        params=params,
        sigma_max=_per_type(f"{prefix}.sigma_max", mapping.get("sigma_max"), types, "sigma_max",
                            minimum=0, maximum=0.999),
        k=_per_type(f"{prefix}.k", mapping.get("k"), types, "k", minimum=0, strict_min=True),
        mobile=_mobile(prefix, mapping, types),
        gravity=_gravity(prefix, mapping.get("gravity"), walls),
        gravity_types=_type_names_list(f"{prefix}.gravity_types", mapping.get("gravity_types"),
                                       names, (True,) * len(types)),
        compaction=compaction,
        attach_to=_attach_to(prefix, mapping.get("attach_to"), names),
    )


def stages_from_list(protocol_list, engine: EngineParams, types, walls) -> list:
    """The stages of the ``protocol`` list, without their insert batches (resolved by
    :func:`resolve_inserts` once the type counts are known); stage names must be unique."""
    if not isinstance(protocol_list, list):
        raise ConfigError("packing.protocol", protocol_list, "a list of stage mappings")
    protocol = [_stage_from_mapping(i, s, engine, types, walls)
                for i, s in enumerate(protocol_list)]
    names = [s.name for s in protocol]
    for i, name in enumerate(names):
        if name in names[:i]:
            raise ConfigError(f"packing.protocol[{i}].name", name, "a unique stage name")
    return protocol


def resolve_inserts(protocol, protocol_list, types, counts) -> tuple:
    """The stages with their insert batches (a batch without a count takes the rest of its
    type), checking that every stage has a sphere present and that a stage's ``types`` key
    names exactly the types present."""
    batches = [_inserts(f"packing.protocol[{i}]", s.get("insert"), types)
               for i, s in enumerate(protocol_list)]
    inserts = _resolve_insert_counts(batches, types, counts)
    inserted_types = {b.type for stage_inserts in inserts for b in stage_inserts}
    present = sum(int(c) for t, c in enumerate(counts) if t not in inserted_types)
    present_types = [t.name for i, t in enumerate(types) if i not in inserted_types]
    for i, stage_inserts in enumerate(inserts):
        present += sum(b.count for b in stage_inserts)
        present_types += [types[b.type].name for b in stage_inserts]
        if present == 0:
            raise ConfigError(f"packing.protocol[{i}].insert", protocol_list[i].get("insert"),
                              "at least one sphere present in every stage (insert a "
                              "type here or in an earlier stage)")
        _check_present(i, protocol_list[i].get("types"), present_types)
    return tuple(dataclasses.replace(stage, insert=insert)
                 for stage, insert in zip(protocol, inserts))
