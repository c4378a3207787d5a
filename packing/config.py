"""The ``packing:`` section of a study config: frozen dataclasses.

Built and validated by ``PackingConfig.from_mapping``.

Layout (all lengths in µm; see ``docs/packing.md`` for every key, unit and default)::

    packing:
      box: [Lx, Ly, Lz]            # µm, the box is [0, L) per axis
      walls: [false, false, true]  # or a list of axis names, e.g. [z]; other axes periodic
      seed: 1
      alpha: 0.1                   # 1/µm, shared rate of every exponential law
      n: 5000                      # or number_density (1/µm³) or solid_fraction,
                                   # only when the types give number fractions
      types:
        grains: {count: 300, radius: {law: lognormal, median: 20, sigma: 0.2, min: 12, max: 35},
                 sigma_max: 0.02, k: 1.0, mass: area, mobile: true, require_contact: true}
      engine: {max_steps: 50000, ...}          # defaults of every stage (EngineParams)
      neighbour: {skin: null, grid: hierarchical}
      checkpoint_every: 5000                   # steps between checkpoints (0: stage ends only)
      accept_unconverged: false                # true: keep a packing that did not converge
      protocol:                                # ordered stages; one default stage if absent
        - {name: pack, max_steps: 20000, sigma_max: {grains: 0.05}}
        - {name: clog, insert: {fines: {count: 4000}}, freeze: [grains],
           gravity: [0, 0, -0.01], gravity_types: [fines], until: settled,
           compaction: {mode: radii, target_solid_fraction: 0.6, rate: 1.0e-4}}

A type named in some stage's ``insert`` is absent before that stage and placed into the pore
space at its start.

Every error is a :class:`pipeline_common.ConfigError` naming the dotted key (prefixed with
``packing.``), the value and what is allowed; unknown keys are errors.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline_common import ConfigError, InputFileError, load_config_file
from pipeline_common.validate import AXES

from . import distributions
from ._validate import boolean, check_keys, choice, number
from .protocol import EngineParams, engine_from_mapping, resolve_inserts, stages_from_list

#: Mass rules: exponent p of m = (r / 1 µm)^p.
MASS_RULES = {"constant": 0, "linear": 1, "area": 2, "volume": 3}
GRIDS = ("hierarchical", "single")


# --------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class TypeConfig:
    """One sphere type.

    Attributes
    ----------
    name : str
        Type name (key under ``types``).
    radius : size law
        A law of :mod:`packing.distributions`.
    count : int or None
        Number of spheres, or ``None`` when ``fraction`` is given.
    fraction : float or None
        Number fraction of the packing-wide N.
    sigma_max : float
        Maximal allowed overlap σ_max (over the smaller diameter), in [0, 1).
    k : float
        Interaction constant (force per µm of window violation for the linear law).
    mass : str
        Mass rule, one of :data:`MASS_RULES` (m = (r/1 µm)^p).
    mobile : bool
        ``False`` keeps the type's spheres fixed (a frozen framework).
    require_contact : bool
        ``False`` lets spheres of this type count as converged without touching anyone
        (rattlers, isolated fines); such spheres are counted and reported.
    """

    name: str
    radius: object
    count: int | None = None
    fraction: float | None = None
    sigma_max: float = 0.01
    k: float = 1.0
    mass: str = "area"
    mobile: bool = True
    require_contact: bool = True

    def to_dict(self) -> dict:
        out = {"radius": self.radius.to_dict(), "sigma_max": self.sigma_max, "k": self.k,
               "mass": self.mass, "mobile": self.mobile, "require_contact": self.require_contact}
        out["count" if self.count is not None else "fraction"] = (
            self.count if self.count is not None else self.fraction)
        return out


_TYPE_KEYS = ("radius", "count", "fraction", "sigma_max", "k", "mass", "mobile",
              "require_contact")


def _type_from_mapping(name, mapping, alpha):
    key = f"packing.types.{name}"
    check_keys(key, mapping, _TYPE_KEYS)
    if "radius" not in mapping:
        raise ConfigError(f"{key}.radius", None, "a size law (required)")
    if ("count" in mapping) == ("fraction" in mapping):
        raise ConfigError(f"{key}.count", mapping.get("count"),
                          "exactly one of count (number of spheres) or fraction (number "
                          "fraction of packing.n)")
    defaults = TypeConfig(name=name, radius=None)
    return TypeConfig(
        name=name,
        radius=distributions.law_from_mapping(f"{key}.radius", mapping["radius"], alpha),
        count=number(f"{key}.count", mapping["count"], minimum=0, integer=True)
        if "count" in mapping else None,
        fraction=number(f"{key}.fraction", mapping["fraction"], minimum=0, maximum=1)
        if "fraction" in mapping else None,
        sigma_max=number(f"{key}.sigma_max", mapping.get("sigma_max", defaults.sigma_max),
                         minimum=0, maximum=0.999),
        k=number(f"{key}.k", mapping.get("k", defaults.k), minimum=0, strict_min=True),
        mass=choice(f"{key}.mass", mapping.get("mass", defaults.mass), MASS_RULES),
        mobile=boolean(f"{key}.mobile", mapping.get("mobile", defaults.mobile)),
        require_contact=boolean(f"{key}.require_contact",
                                mapping.get("require_contact", defaults.require_contact)),
    )


def _types_from_mapping(mapping, alpha) -> tuple:
    """The types of the packing section ``mapping``: all with counts, or all with number
    fractions summing to 1 and exactly one total (``n``, ``number_density`` or
    ``solid_fraction``)."""
    types_map = mapping.get("types")
    if not isinstance(types_map, dict) or not types_map:
        raise ConfigError("packing.types", types_map,
                          "a non-empty mapping of type name -> type settings")
    types = tuple(_type_from_mapping(str(name), spec, alpha)
                  for name, spec in types_map.items())
    totals = {k: mapping.get(k) for k in ("n", "number_density", "solid_fraction")
              if mapping.get(k) is not None}
    if types[0].count is not None:
        if any(t.count is None for t in types):
            bad = next(t for t in types if t.count is None)
            raise ConfigError(f"packing.types.{bad.name}.fraction", bad.fraction,
                              "a count, like the other types (do not mix counts and "
                              "fractions)")
        if totals:
            key = next(iter(totals))
            raise ConfigError(f"packing.{key}", totals[key],
                              "nothing: every type gives a count (use fractions with a "
                              "total)")
        if sum(t.count for t in types) == 0:
            raise ConfigError("packing.types", types_map, "at least one sphere in total")
    else:
        if any(t.fraction is None for t in types):
            bad = next(t for t in types if t.fraction is None)
            raise ConfigError(f"packing.types.{bad.name}.count", bad.count,
                              "a fraction, like the other types")
        total_fraction = sum(t.fraction for t in types)
        if abs(total_fraction - 1.0) > 1e-9:
            raise ConfigError("packing.types", {t.name: t.fraction for t in types},
                              f"number fractions summing to 1 (they sum to "
                              f"{total_fraction:.6g})")
        if len(totals) != 1:
            raise ConfigError("packing.n", totals or None,
                              "exactly one of n, number_density (1/µm³) or solid_fraction "
                              "when the types give fractions")
    return types


@dataclass(frozen=True)
class NeighbourConfig:
    """Neighbour search.

    Attributes
    ----------
    skin : float or None
        Verlet skin in µm; ``None`` uses 0.3 × the median drawn radius.
    grid : {"hierarchical", "single"}
        ``hierarchical``: size-aware multi-level grid (Ogarko & Luding 2012), cost per
        sphere independent of the size ratio; ``single``: one linked-cell grid sized by the
        largest sphere (for comparison only; collapses for wide size ratios).
    level_ratio : float
        Cell-size ratio between consecutive levels of the hierarchical grid.
    """

    skin: float | None = None
    grid: str = "hierarchical"
    level_ratio: float = 2.0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _neighbour_from_mapping(value) -> NeighbourConfig:
    """The ``neighbour`` subsection."""
    check_keys("packing.neighbour", value, ("skin", "grid", "level_ratio"))
    return NeighbourConfig(
        skin=number("packing.neighbour.skin", value.get("skin"), minimum=0,
                    strict_min=True, optional=True),
        grid=choice("packing.neighbour.grid", value.get("grid", "hierarchical"),
                    GRIDS),
        level_ratio=number("packing.neighbour.level_ratio",
                           value.get("level_ratio", 2.0), minimum=1.2, maximum=8),
    )


@dataclass(frozen=True)
class PackingConfig:
    """The validated ``packing:`` section (see the module docstring for the layout).

    Build it with :meth:`from_mapping` (or :func:`load` from a file); :meth:`to_dict` gives
    the resolved mapping, which :meth:`from_mapping` accepts again.
    """

    box: tuple
    types: tuple
    walls: tuple = (False, False, False)
    seed: int = 0
    alpha: float | None = None
    n: int | None = None
    number_density: float | None = None
    solid_fraction: float | None = None
    engine: EngineParams = field(default_factory=EngineParams)
    neighbour: NeighbourConfig = field(default_factory=NeighbourConfig)
    protocol: tuple = ()
    checkpoint_every: int = 5000
    accept_unconverged: bool = False

    KEYS = ("box", "walls", "seed", "alpha", "n", "number_density", "solid_fraction", "types",
            "engine", "neighbour", "protocol", "checkpoint_every", "accept_unconverged")

    @property
    def periodic(self) -> np.ndarray:
        """Periodicity per axis (every axis without walls)."""
        return ~np.asarray(self.walls, dtype=bool)

    @property
    def type_names(self) -> tuple:
        return tuple(t.name for t in self.types)

    def counts(self) -> np.ndarray:
        """Number of spheres of each type (number fractions resolved by largest remainder)."""
        if self.types[0].count is not None:
            return np.array([t.count for t in self.types], dtype=np.int64)
        volume = float(np.prod(self.box))
        if self.n is not None:
            total = self.n
        elif self.number_density is not None:
            total = int(round(self.number_density * volume))
        else:
            mean_volume = sum(t.fraction * t.radius.mean_volume() for t in self.types)
            total = int(round(self.solid_fraction * volume / mean_volume))
        exact = np.array([t.fraction for t in self.types]) * total
        counts = np.floor(exact).astype(np.int64)
        remainder_order = np.argsort(-(exact - counts), kind="stable")
        counts[remainder_order[: total - counts.sum()]] += 1
        return counts

    @classmethod
    def from_mapping(cls, mapping) -> PackingConfig:
        """Validate the packing section ``mapping`` and fill defaults.

        Raises
        ------
        pipeline_common.ConfigError
            For the first invalid or unknown key, with keys prefixed ``packing.``.
        """
        check_keys("packing", mapping, cls.KEYS)
        box = mapping.get("box")
        if not isinstance(box, (list, tuple)) or len(box) != 3:
            raise ConfigError("packing.box", box, "three positive edge lengths in µm")
        box = tuple(number(f"packing.box[{i}]", v, minimum=0, strict_min=True)
                    for i, v in enumerate(box))
        walls = _walls(mapping.get("walls", [False, False, False]))
        seed = number("packing.seed", mapping.get("seed", 0), minimum=0, integer=True)
        alpha = mapping.get("alpha")
        if alpha is not None:
            alpha = number("packing.alpha", alpha)
            if alpha == 0:
                raise ConfigError("packing.alpha", alpha, "a non-zero rate in 1/µm")
        types = _types_from_mapping(mapping, alpha)
        n = number("packing.n", mapping.get("n"), minimum=1, integer=True, optional=True)
        density = number("packing.number_density", mapping.get("number_density"), minimum=0,
                         strict_min=True, optional=True)
        solid = number("packing.solid_fraction", mapping.get("solid_fraction"), minimum=0,
                       strict_min=True, maximum=0.95, optional=True)
        engine = engine_from_mapping("packing.engine", mapping.get("engine", {}), EngineParams())
        neighbour = _neighbour_from_mapping(mapping.get("neighbour", {}))
        checkpoint_every = number("packing.checkpoint_every",
                                  mapping.get("checkpoint_every", cls.checkpoint_every),
                                  minimum=0, integer=True)
        protocol_list = mapping.get("protocol") or [{"name": "main"}]
        protocol = stages_from_list(protocol_list, engine, types, walls)
        accept_unconverged = boolean("packing.accept_unconverged",
                                     mapping.get("accept_unconverged", False))
        cfg = cls(box=box, types=types, walls=walls, seed=seed, alpha=alpha, n=n,
                  number_density=density, solid_fraction=solid, engine=engine,
                  neighbour=neighbour, checkpoint_every=checkpoint_every,
                  accept_unconverged=accept_unconverged)
        protocol = resolve_inserts(protocol, protocol_list, types, cfg.counts())
        cfg = dataclasses.replace(cfg, protocol=protocol)
        _check_feasible(cfg, protocol_list)
        return cfg

    def to_dict(self) -> dict:
        """The resolved config as a plain mapping (JSON/YAML-serialisable)."""
        out = {"box": list(self.box), "walls": list(self.walls), "seed": self.seed,
               "types": {t.name: t.to_dict() for t in self.types},
               "engine": self.engine.to_dict(), "neighbour": self.neighbour.to_dict(),
               "protocol": [s.to_dict(self.type_names) for s in self.protocol],
               "checkpoint_every": self.checkpoint_every,
               "accept_unconverged": self.accept_unconverged}
        for key in ("alpha", "n", "number_density", "solid_fraction"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


def _walls(value):
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(
            isinstance(v, bool) for v in value):
        return tuple(value)
    if isinstance(value, (list, tuple)) and all(v in AXES for v in value):
        return tuple(axis in value for axis in AXES)
    raise ConfigError("packing.walls", value,
                      "three booleans (walls per axis x, y, z) or a list of axis names such "
                      "as [z]")


def _read_mapping(path: Path) -> dict:
    """The top-level mapping of the YAML or JSON file ``path`` (read strictly: a key given
    twice is refused)."""
    mapping = load_config_file(path)
    if not isinstance(mapping, dict):
        raise InputFileError(path, "top level must be a mapping (a study or a packing "
                                   "section)")
    return mapping


def _section_file(value: str, study: Path | None) -> Path:
    """The file a study's ``packing: PATH`` names: relative to the study's folder, the
    working directory or the repository (as the workflow resolves it)."""
    folders = ([study.parent] if study is not None else []) + [
        Path.cwd(), Path(__file__).resolve().parents[1]]
    candidates = [Path(value)] if Path(value).is_absolute() else [f / value for f in folders]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise ConfigError("packing", value, "a mapping, or the path of an existing YAML/JSON "
                          "file (tried " + ", ".join(map(str, candidates)) + ")")
    return found


def load(source) -> PackingConfig:
    """Load the packing config from a path (YAML or JSON) or a mapping.

    A mapping or file whose top level has a ``packing`` key is a whole study; its
    ``packing`` section is used: a mapping, or the path of a file holding the section
    (relative to the study's folder, the working directory or the repository, tried in
    that order), as in ``config/config.yaml``. Otherwise the top level is the packing
    section itself.

    Raises
    ------
    pipeline_common.InputFileError
        If the file cannot be read or parsed, or repeats a key in one mapping.
    pipeline_common.ConfigError
        If the section is invalid, or names a file that does not exist.
    """
    if isinstance(source, PackingConfig):
        return source
    study = Path(source) if isinstance(source, (str, Path)) else None
    mapping = _read_mapping(study) if study is not None else source
    if isinstance(mapping, dict) and "packing" in mapping:
        mapping = mapping["packing"]
        if isinstance(mapping, (str, Path)):
            mapping = _read_mapping(_section_file(str(mapping), study))
            mapping = mapping.get("packing", mapping)
    return PackingConfig.from_mapping(mapping)


# --------------------------------------------------------------------------- feasibility
def _present_per_stage(cfg: PackingConfig):
    """Per stage, the indices of the types present in it (a type named in some stage's
    insert is absent before that stage)."""
    first_insert = {}
    for i, stage in enumerate(cfg.protocol):
        for batch in stage.insert:
            first_insert.setdefault(batch.type, i)
    return [[t for t in range(len(cfg.types)) if first_insert.get(t, 0) <= i]
            for i in range(len(cfg.protocol))]


def _sigma_key(cfg: PackingConfig, protocol_list, index: int, type_index: int) -> str:
    """The key that set σ_max of a type in a stage: the stage's override or the type's own."""
    name = cfg.types[type_index].name
    if name in (protocol_list[index].get("sigma_max") or {}):
        return f"packing.protocol[{index}].sigma_max.{name}"
    return f"packing.types.{name}.sigma_max"


def _check_window_reachable(cfg: PackingConfig, protocol_list, present) -> None:
    """σ_max = 0 with contact_tolerance = 0 leaves no overlap window a touching pair can be
    in (touching means σ > −contact_tolerance, allowed means σ <= σ_max): such a stage can
    never converge."""
    for i, stage in enumerate(cfg.protocol):
        if stage.params.until != "converged" and i != len(cfg.protocol) - 1:
            continue  # neither stops at convergence nor decides the packing's convergence
        for t in present[i]:
            needs_partner = cfg.types[t].require_contact or any(stage.attach_to[t])
            if needs_partner and stage.sigma_max[t] == 0 and stage.params.contact_tolerance == 0:
                raise ConfigError(_sigma_key(cfg, protocol_list, i, t), 0.0,
                                  "a number > 0, or contact_tolerance > 0 (packing.engine or "
                                  f"packing.protocol[{i}]): with both 0 a sphere must touch a "
                                  "partner with exactly zero overlap, which it never meets; "
                                  "or require_contact: false for this type")


def _check_room_for_spheres(cfg: PackingConfig, protocol_list, present) -> None:
    """Refuse more sphere volume than the box can hold within the overlap limits.

    A pair within its window overlaps by at most σ_max times the smaller diameter, so its
    centre distance is at least (1 − σ_max)(r_i + r_j): spheres shrunk by (1 − σ_max) are
    disjoint, and their volume fraction is below 1. Hence the nominal solid fraction
    φ = Σ V_i / V_box of a packing that meets the windows is at most 1 / (1 − σ_max)³
    (σ_max the largest of the types present), or 1 / ((1 − σ_max)(1 − b))³ when radii may
    shrink by the fraction b (radius_bound). φ is the expectation from the counts and size
    laws; a compaction sets it to its target from that stage on (a ``max`` compaction stops
    at the densest state that meets the windows, so it passes, and so do the inserts after it).
    """
    counts = cfg.counts()
    mean_volumes = [t.radius.mean_volume() for t in cfg.types]
    box_volume = float(np.prod(cfg.box))
    inserted = {b.type for stage in cfg.protocol for b in stage.insert}
    fraction = sum(int(c) * v for t, (c, v) in enumerate(zip(counts, mean_volumes))
                   if t not in inserted) / box_volume
    shrink = 0.0
    for i, stage in enumerate(cfg.protocol):
        added = sum(b.count * mean_volumes[b.type] for b in stage.insert) / box_volume
        fraction = None if fraction is None else fraction + added
        if stage.compaction is not None:
            target = stage.compaction.target_solid_fraction
            fraction = None if target == "max" else target  # "max" stops below the limit
        shrink = max(shrink, stage.params.radius_bound)
        sigma = max(stage.sigma_max[t] for t in present[i])
        limit = 1.0 / ((1.0 - sigma) * (1.0 - shrink)) ** 3
        if fraction is not None and fraction > limit:
            key, given = ((f"packing.protocol[{i}].insert", protocol_list[i]["insert"])
                          if stage.insert else
                          ("packing.types", {t.name: int(c) for t, c in zip(cfg.types, counts)}))
            raise ConfigError(
                key, given,
                f"spheres the box can hold: their nominal solid fraction Σ V_i / V_box would be "
                f"{fraction:.3g} in stage {stage.name!r} (box {list(cfg.box)} µm), but with "
                f"overlaps <= σ_max = {sigma:g} (and radii shrinking by at most radius_bound = "
                f"{shrink:g}) it is at most 1 / ((1 − σ_max)(1 − radius_bound))³ = {limit:.3g}; "
                "enlarge packing.box or lower the counts")


def check_box(box, periodic, r_max: float, skin: float, key: str = "packing.box",
              value=None) -> None:
    """Refuse a periodic box too small for the minimum-image convention.

    ``key`` and ``value`` name what to change (default: the box edge itself)."""
    reach = 2.0 * r_max + skin
    for axis, (length, is_periodic) in enumerate(zip(box, periodic)):
        if is_periodic and length <= 2.0 * reach:
            raise ConfigError(f"{key}[{axis}]" if value is None else key,
                              length if value is None else value,
                              f"more than twice the largest interaction range on periodic "
                              f"axes (> {2 * reach:.4g} µm for r_max = {r_max:.4g} µm; "
                              f"box edge {length:.4g} µm)")


def _check_spheres_fit_box(cfg: PackingConfig) -> None:
    """The largest radius the size laws can draw must fit the box: the periodic
    minimum-image rule (the skin counted when packing.neighbour.skin is given; the run
    checks again with the drawn radii and the derived skin) and, between two walls, one
    diameter."""
    r_max = max(float(t.radius.r_max) for t in cfg.types)
    check_box(cfg.box, cfg.periodic, r_max, cfg.neighbour.skin or 0.0)
    for axis, (length, wall) in enumerate(zip(cfg.box, cfg.walls)):
        if wall and 2.0 * r_max > length:
            raise ConfigError(f"packing.box[{axis}]", length,
                              f"at least the largest diameter between the walls on axis "
                              f"{AXES[axis]} ({2 * r_max:.4g} µm)")


def check_attraction_within_skin(cfg: PackingConfig, skin: float, derived: bool = False) -> None:
    """Refuse an attraction range beyond the Verlet skin: attraction partners are found
    among the listed pairs, which reach only ``skin`` beyond contact, so a farther partner
    would silently be ignored. ``derived``: the skin is the run's default (0.3 × the median
    drawn radius), named as such in the message."""
    for index, stage in enumerate(cfg.protocol):
        value = stage.params.attraction_range
        if value is None or value <= skin:
            continue
        inherited = value == cfg.engine.attraction_range
        key = ("packing.engine.attraction_range" if inherited
               else f"packing.protocol[{index}].attraction_range")
        source = ("packing.neighbour.skin: null, so 0.3 × the median drawn radius"
                  if derived else "packing.neighbour.skin")
        raise ConfigError(key, value, f"at most the Verlet skin ({source} = {skin:.4g} µm): "
                          "attraction partners are found among the listed pairs, which reach "
                          "only the skin beyond contact; raise packing.neighbour.skin or lower "
                          "the range")


def _check_feasible(cfg: PackingConfig, protocol_list) -> None:
    """Refuse packings that cannot meet the convergence criterion whatever the run does."""
    present = _present_per_stage(cfg)
    if cfg.neighbour.skin is not None:
        check_attraction_within_skin(cfg, cfg.neighbour.skin)
    _check_spheres_fit_box(cfg)
    _check_window_reachable(cfg, protocol_list, present)
    _check_room_for_spheres(cfg, protocol_list, present)
