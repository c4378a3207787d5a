"""The study config: loaded, validated before any job starts, expanded into sweep variants.

Validation happens in two passes, both at parse time (so a dry run already rejects a bad
study): the study-level keys against ``workflow/schemas/config.schema.yaml`` (which also
fills the defaults), then every stage section through its package's
``<Stage>Config.from_mapping``. Every error is a ``pipeline_common.ConfigError`` naming the
dotted key, the value and what is allowed.
"""
import copy
import importlib
import itertools
import json
import re
import sys
from pathlib import Path

import jsonschema
import yaml
from snakemake.utils import validate

from pipeline_common import ConfigError, InputFileError, load_config_file
from analysis.config import AnalysisConfig
from analysis.blockwise import blockwise_estimate, uses_blockwise
from analysis.core import memory_estimate
from pipeline_common import ResourceError, available_memory_bytes
from voxelize.io import chunk_shape
from voxelize.grid import whole_voxel_grid
from voxelize.scan import ScanConfig, coarsened_shape, open_scan, region_voxels

SCHEMA = "../schemas/config.schema.yaml"
STAGE_CONFIG_CLASSES = {
    "packing": "PackingConfig",
    "voxelize": "VoxelizeConfig",
    "analysis": "AnalysisConfig",
    "lbm": "LBMConfig",
}


# ---------------------------------------------------------------------------------------
# Loading: every config file is read again with the strict loader, which refuses a key given
# twice in one mapping (Snakemake's loader keeps the last value silently). A --configfile
# that defines `study:` is a whole study and replaces config/config.yaml instead of being
# deep-merged into it (merging two studies' sphere types would silently mix them). A
# --configfile without `study:` overlays the default study.
# ---------------------------------------------------------------------------------------
def _read_config_files_strictly():
    """Every config file Snakemake loaded, as the strict loader reads it (path -> content)."""
    return {str(f): load_config_file(f) or {} for f in workflow.configfiles}


def _replace_default_study_by_cli_study(contents):
    settings = workflow.config_settings
    cli_files = [str(f) for f in settings.configfiles]
    if not cli_files or settings.replace_workflow_config:
        return
    whole = [f for f in cli_files if isinstance(contents.get(f), dict) and "study" in contents[f]]
    if whole:
        config.clear()
        config.update(copy.deepcopy(settings.overwrite_config))
        print(f"Study file {', '.join(whole)} defines `study:`: it replaces config/config.yaml "
              "(files without `study:` and --config values overlay it).", file=sys.stderr)


# ---------------------------------------------------------------------------------------
# Pass 1: the study-level schema, with messages naming key, value and what is allowed.
# ---------------------------------------------------------------------------------------
def _dotted(path):
    """``["sweeps", "seed", 1]`` -> ``sweeps.seed[1]`` (the stage packages' key style)."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def _allowed_text(error):
    schema, kind = error.schema, error.validator
    expected = error.validator_value
    if kind == "enum":
        text = "one of " + ", ".join(repr(v) for v in expected)
    elif kind == "type":
        types = expected if isinstance(expected, list) else [expected]
        text = "a value of type " + " or ".join(types)
    elif kind in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        sign = {"minimum": ">=", "maximum": "<=", "exclusiveMinimum": ">",
                "exclusiveMaximum": "<"}[kind]
        text = f"a number {sign} {expected}"
    elif kind == "pattern":
        text = f"a string matching {expected}"
    elif kind in ("minItems", "maxItems", "minProperties", "maxProperties"):
        text = f"{'at least' if kind.startswith('min') else 'at most'} {expected} entries"
    elif kind == "uniqueItems":
        text = "a list without repeated values"
    else:
        text = error.message
    description = schema.get("description") if isinstance(schema, dict) else None
    return f"{text} ({' '.join(description.split())})" if description else text


def _schema_error(error):
    """Turn a jsonschema ValidationError into a ConfigError that names the offending key."""
    path = list(error.absolute_path)
    if error.validator == "additionalProperties":
        known = sorted(error.schema.get("properties", {}))
        unknown = sorted(set(error.instance) - set(known))[0]
        return ConfigError(_dotted(path + [unknown]), error.instance[unknown],
                           "one of the known keys " + ", ".join(known))
    if error.validator == "required":
        missing = next(k for k in error.validator_value if k not in error.instance)
        described = error.schema["properties"][missing].get("description", "")
        return ConfigError(_dotted(path + [missing]), None,
                           "a value is required: " + " ".join(described.split()))
    if error.validator == "oneOf":
        branches = " | ".join(_allowed_text(sub) for sub in error.context) or error.message
        return ConfigError(_dotted(path), error.instance, branches)
    return ConfigError(_dotted(path) or "<study>", error.instance, _allowed_text(error))


def _check_schema(study):
    schema_path = Path(workflow.current_basedir.get_path_or_uri(secret_free=True)) / SCHEMA
    schema = yaml.safe_load(schema_path.read_text())
    validator = jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(study))
    if error is not None:
        raise _schema_error(error)


# ---------------------------------------------------------------------------------------
# Pass 2: each stage section through its own package, which fills its defaults.
# ---------------------------------------------------------------------------------------
def _plain(mapping):
    """Round-trip through JSON: tuples become lists, numpy scalars become numbers."""
    return json.loads(json.dumps(mapping, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def resolve_stage_section(stage, section, origin=None):
    """Validate ``section`` with ``<stage>.config.<Stage>Config`` and return its resolved dict.

    Parameters
    ----------
    stage : str
        ``packing``, ``voxelize``, ``analysis`` or ``lbm``.
    section : dict
        The section as written in the study config.
    origin : str, optional
        Where the section came from (a sweep variant), appended to the key of an error.
    """
    config_class = getattr(importlib.import_module(f"{stage}.config"), STAGE_CONFIG_CLASSES[stage])
    try:
        resolved = config_class.from_mapping(section)
    except ConfigError as err:
        key = err.key if err.key.split(".")[0] == stage else f"{stage}.{err.key}"
        if origin:
            key = f"{key} (in {origin})"
        raise ConfigError(key, err.value, err.allowed) from None
    return _plain(resolved.to_dict())


def _load_packing_section(value):
    """The packing section inline, or loaded from a YAML file (``packing:`` key or top level)."""
    if isinstance(value, dict):
        return copy.deepcopy(value)
    candidates = [Path(value), Path(workflow.basedir) / value]
    path = next((p for p in candidates if p.is_file()), None)
    if path is None:
        raise ConfigError("packing", value, "a mapping, or the path of an existing YAML file "
                                            "(relative to the working directory or the repository)")
    loaded = load_config_file(path) or {}
    if not isinstance(loaded, dict):
        raise ConfigError("packing", value, "the path of a YAML file holding a mapping (a "
                                            "packing section, or a study with `packing:`)")
    return loaded.get("packing", loaded)


def resolve_scan_section(section):
    """The ``image:`` section validated by :class:`voxelize.scan.ScanConfig`, its path made
    absolute (relative to the working directory, else to the repository)."""
    scan = ScanConfig.from_mapping(section)
    candidates = [Path(scan.path), Path(workflow.basedir) / scan.path]
    found = next((p for p in candidates if p.is_file()), None)
    if found is None:
        raise ConfigError("image.path", section["path"], "an existing file (tried "
                          + ", ".join(map(str, candidates)) + ")")
    return ScanConfig.from_mapping({**section, "path": str(found.resolve())})


# ---------------------------------------------------------------------------------------
# Sweeps: the Cartesian product of the swept values; each combination is one variant.
# ---------------------------------------------------------------------------------------
def _format_value(value):
    return f"{value:g}" if isinstance(value, float) else str(value)


def _type_names(packing):
    return list(packing.get("types", {}))


def _set_sigma_max(packing, type_name, value):
    packing["types"][type_name]["sigma_max"] = value


def _sweep_axes(sweeps, packing):
    """One list of (name part, override function) per swept parameter."""
    axes = []
    if "seed" in sweeps:
        axes.append([(f"seed{seed}", lambda p, s=seed: p.__setitem__("seed", s))
                     for seed in sweeps["seed"]])
    sigma = sweeps.get("sigma_max")
    if isinstance(sigma, list):
        axes.append([(f"smax{_format_value(float(v))}",
                      lambda p, v=v: [_set_sigma_max(p, t, v) for t in _type_names(p)])
                     for v in sigma])
    elif isinstance(sigma, dict):
        for type_name, values in sigma.items():
            if type_name not in _type_names(packing):
                raise ConfigError(f"sweeps.sigma_max.{type_name}", values,
                                  "a sphere type of packing.types: " + ", ".join(map(str, _type_names(packing))))
            axes.append([(f"smax-{type_name}{_format_value(float(v))}",
                          lambda p, t=type_name, v=v: _set_sigma_max(p, t, v))
                         for v in values])
    if "protocol" in sweeps:
        axes.append([(f"protocol-{name}", lambda p, s=stages: p.__setitem__("protocol", copy.deepcopy(s)))
                     for name, stages in sweeps["protocol"].items()])
    return axes


def expand_variants(study):
    """Return ``{variant name: resolved packing section}`` for every sweep combination."""
    base = _load_packing_section(study["packing"])
    axes = _sweep_axes(study["sweeps"], base)
    variants = {}
    for combination in itertools.product(*axes):
        name = "_".join(part for part, _ in combination) or "base"
        section = copy.deepcopy(base)
        for _, override in combination:
            override(section)
        variants[name] = resolve_stage_section("packing", section, origin=f"sweep variant {name}" if axes else None)
    return variants


# ---------------------------------------------------------------------------------------
# The validated study, as module-level constants the rules use.
# ---------------------------------------------------------------------------------------
_replace_default_study_by_cli_study(_read_config_files_strictly())
_check_schema(config)
validate(config, SCHEMA)  # fills the schema defaults into config

STUDY = config["study"]
IMAGE_STUDY = "image" in config  # a scanned image instead of a packing (voxelize.scan)
SCAN_VARIANT = "scan"
if IMAGE_STUDY == ("packing" in config):
    raise ConfigError("packing" if IMAGE_STUDY else "image", config.get("packing"),
                      "exactly one of packing: (spheres to pack and voxelize) and image: (a "
                      "scanned image, docs/workflow.md)")
if IMAGE_STUDY and config["sweeps"]:
    raise ConfigError("sweeps", config["sweeps"], "no sweeps in an image study (they vary "
                      "the packing); use one study file per image")
SCAN = resolve_scan_section(config["image"]) if IMAGE_STUDY else None
VARIANTS = {SCAN_VARIANT: None} if IMAGE_STUDY else expand_variants(config)
# Defaults the workflow sets where a study leaves a stage key out (the CLIs' own defaults
# differ): the LBM checkpoints every LBM_CHECKPOINT_EVERY steps, so a killed permeability job
# resumes (docs/faults.md).
LBM_CHECKPOINT_EVERY = 1000
WORKFLOW_STAGE_DEFAULTS = {"lbm": {"checkpoint_every": LBM_CHECKPOINT_EVERY}}
# The analysis keeps to the memory its job books: an image whose in-memory analysis would
# need more is analysed block by block (analysis.memory, docs/analysis.md).
if not {"memory", "memory_limit_gib"} & set(config["analysis"]):
    WORKFLOW_STAGE_DEFAULTS["analysis"] = {"memory": config["resources"]["analysis"]["mem_mb"]}


def _as_list(value):
    return list(value) if isinstance(value, (list, tuple)) else [value]


# `lbm.bounce_back` may list several schemes: the first is the study's (permeability_<axis>.json),
# each further one runs on the same flow images beside it (bounce_back_<scheme>/).
_LBM_SECTION = {**WORKFLOW_STAGE_DEFAULTS["lbm"], **config["lbm"]}
_BOUNCE_BACK_LIST = _as_list(_LBM_SECTION.pop("bounce_back")) if "bounce_back" in config["lbm"] else []
if "bounce_back" in config["lbm"] and not _BOUNCE_BACK_LIST:
    raise ConfigError("lbm.bounce_back", config["lbm"]["bounce_back"],
                      "a no-slip scheme or a non-empty list of them (the first is the study's)")
STAGE_SECTIONS = {stage: resolve_stage_section(
                      stage, {**WORKFLOW_STAGE_DEFAULTS.get(stage, {}), **config[stage]})
                  for stage in ("voxelize", "analysis")}
STAGE_SECTIONS["lbm"] = resolve_stage_section(
    "lbm", {**_LBM_SECTION, **({"bounce_back": _BOUNCE_BACK_LIST[0]} if _BOUNCE_BACK_LIST else {})})
COMPARED_BOUNCE_BACKS = [resolve_stage_section("lbm", {**_LBM_SECTION, "bounce_back": scheme})["bounce_back"]
                         for scheme in _BOUNCE_BACK_LIST[1:]]
_SCHEMES = [STAGE_SECTIONS["lbm"]["bounce_back"], *COMPARED_BOUNCE_BACKS]
if len(set(_SCHEMES)) != len(_SCHEMES):
    raise ConfigError("lbm.bounce_back", config["lbm"]["bounce_back"], "distinct schemes")


def _resolution_name(voxel_size):
    return f"{float(voxel_size):g}"


LBM_NEEDS_PACKING = any(scheme != "halfway" for scheme in _SCHEMES)  # exact wall positions
if IMAGE_STUDY:  # the scan's voxel size, then its coarsened copies
    SCAN_FACTORS = {_resolution_name(SCAN.voxel_size * f): f for f in (1, *SCAN.coarsen)}
    RESOLUTIONS = list(SCAN_FACTORS)
    STAGE_SECTIONS["image"] = SCAN.to_dict()
    if LBM_NEEDS_PACKING:
        raise ConfigError("lbm.bounce_back", config["lbm"]["bounce_back"],
                          "halfway in an image study (a scan has no spheres to cast exact "
                          "wall distances from)")
else:
    RESOLUTIONS = [_resolution_name(h) for h in _as_list(STAGE_SECTIONS["voxelize"]["voxel_size"])]
FLOW_AXES = [str(a).lower() for a in _as_list(STAGE_SECTIONS["lbm"]["axis"])]
RESOURCES = config["resources"]
REPORT = config["report"]
FLOW_REGION = config["subvolumes"]["flow"]

ANALYSIS_FIGURES = {"s2": "S2", "chords": "chord lengths", "psd": "pore size distribution",
                    "porosity": "porosity profiles"}
PLOT_RESOURCES = dict(mem_mb=RESOURCES["plots"]["mem_mb"], runtime=RESOURCES["plots"]["runtime"])
RENDER_ENV = "PYVISTA_OFF_SCREEN=true VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow"

REPORT_MEASURES = ("porosity", "s2", "chords", "psd")  # the analysis figures of the report
if not set(REPORT_MEASURES) <= set(STAGE_SECTIONS["analysis"]["measures"]):
    raise ConfigError("analysis.measures", STAGE_SECTIONS["analysis"]["measures"],
                      "a list including " + ", ".join(REPORT_MEASURES) + " (the report draws them)")
if len(set(RESOLUTIONS)) != len(RESOLUTIONS):
    raise ConfigError("voxelize.voxel_size", STAGE_SECTIONS["voxelize"]["voxel_size"],
                      "distinct voxel sizes")
if FLOW_REGION and not all(FLOW_REGION[i + 3] > FLOW_REGION[i] for i in range(3)):
    raise ConfigError("subvolumes.flow", FLOW_REGION,
                      "[x0, y0, z0, x1, y1, z1] in µm with x1 > x0, y1 > y0 and z1 > z0")


def _shrinking_stages(packing):
    """The stages of a resolved packing section whose compaction shrinks the box."""
    return [i for i, stage in enumerate(packing["protocol"])
            if (stage["compaction"] or {}).get("mode") == "box"]


def _flow_grid(box, periodic, h, crop):
    """The grid of the flow sub-volume at voxel size h (errors keyed subvolumes.flow)."""
    try:
        return whole_voxel_grid(box, h, periodic, FLOW_REGION, crop)[0]
    except ConfigError as err:
        raise ConfigError("subvolumes.flow", FLOW_REGION,
                          f"a sub-volume the voxelizer can image at h = {h:g} µm: "
                          f"{err.key} {err.allowed}") from None


def _check_analysis_memory(grid, analysis):
    """The analysis of the image of ``grid`` must fit its memory budget (analysis.memory,
    by default the job's resources.analysis.mem_mb): in memory, or else block by block."""
    config = AnalysisConfig.from_mapping(analysis)
    budget = config.budget_bytes or available_memory_bytes()
    if not uses_blockwise(grid.shape, config, grid.periodic, grid.voxel_size):
        return
    peak = memory_estimate(grid.shape, config, grid.periodic, grid.voxel_size)["peak"]
    try:
        if config.blockwise is False:
            raise ResourceError(f"its in-memory analysis needs {peak / 2**30:.3g} GiB and "
                                "analysis.blockwise is false")
        blockwise_estimate(grid.shape, chunk_shape(grid.shape), config, grid.periodic,
                           grid.voxel_size, budget)
    except ResourceError as err:
        raise ConfigError("voxelize.voxel_size", grid.voxel_size,
                          f"a voxel size whose image ({grid.shape} voxels) the analysis can "
                          f"handle within its budget of {budget / 2**30:.3g} GiB "
                          f"(analysis.memory, default resources.analysis.mem_mb): {err}; raise "
                          "the budget or choose a coarser voxel size or a smaller "
                          "voxelize.region") from None


def check_study_geometry(variants, voxelize, lbm_ranks):
    """Refuse, at parse time, images and flow sub-volumes that do not fit a variant's box.

    Per variant and voxel size: the voxel size fits and divides the box or voxelize.region
    (or voxelize.crop is set), the region lies in the box along walled axes, the flow
    sub-volume likewise, the analysis of each image fits its budget (in memory or block by
    block), and the LBM gets at least 2 planes per rank along each flow
    axis.
    A box that shrinks (compaction mode box) is known only after the run: it needs
    voxelize.crop.
    """
    planes = 2 * lbm_ranks
    for name, packing in variants.items():
        origin = f" (in sweep variant {name})" if len(variants) > 1 else ""
        shrinking = _shrinking_stages(packing)
        if shrinking:
            if not voxelize["crop"]:
                raise ConfigError(f"voxelize.crop{origin}", voxelize["crop"],
                                  f"true: packing.protocol[{shrinking[0]}] shrinks the box "
                                  "(compaction mode box), so the final box, and whether the "
                                  "voxel sizes divide it, is known only after the run")
            continue
        box, periodic = packing["box"], [not wall for wall in packing["walls"]]
        for h in _as_list(voxelize["voxel_size"]):
            try:
                grid, _ = whole_voxel_grid(box, h, periodic, voxelize["region"], voxelize["crop"])
                _check_analysis_memory(grid, STAGE_SECTIONS["analysis"])
                if FLOW_REGION:
                    grid = _flow_grid(box, periodic, h, voxelize["crop"])
            except ConfigError as err:
                raise ConfigError(f"{err.key}{origin}", err.value, err.allowed) from None
            for axis in FLOW_AXES:
                n = grid.shape["xyz".index(axis)]
                if n < planes:
                    key = "subvolumes.flow" if FLOW_REGION else "voxelize.voxel_size"
                    raise ConfigError(f"{key}{origin}", FLOW_REGION or h,
                                      f"at least {planes} voxels along the flow axis {axis} "
                                      f"(2 per LBM rank, resources.lbm.tasks = {lbm_ranks}); "
                                      f"h = {h:g} µm gives {n}")


def check_scan_geometry(scan, lbm_ranks):
    """Refuse, at parse time, a flow sub-volume outside the scan or too thin for the LBM
    ranks, at every resolution of an image study (the scan's shape is read, not its voxels)."""
    try:
        shape = open_scan(scan).shape
    except InputFileError as err:
        raise ConfigError("image.path", scan.path, f"a readable scan: {err}") from None
    for name, factor in SCAN_FACTORS.items():
        full = coarsened_shape(shape, factor)
        if min(full) < 1:
            raise ConfigError("image.coarsen", list(scan.coarsen), f"factors that leave at "
                              f"least one voxel of the {list(shape)} scan; {factor} does not")
        grid = full
        if FLOW_REGION:
            try:
                lo, hi = region_voxels(FLOW_REGION, float(name), full)
            except ConfigError as err:
                raise ConfigError("subvolumes.flow", FLOW_REGION, f"at h = {name} µm, {err.allowed}") from None
            grid = [b - a for a, b in zip(lo, hi)]
        for axis in FLOW_AXES:
            n = grid["xyz".index(axis)]
            if n < 2 * lbm_ranks:
                raise ConfigError("subvolumes.flow" if FLOW_REGION else "image.coarsen",
                                  FLOW_REGION or list(scan.coarsen),
                                  f"at least {2 * lbm_ranks} voxels along the flow axis {axis} "
                                  f"(2 per LBM rank); h = {name} µm gives {n}")


if IMAGE_STUDY:
    check_scan_geometry(SCAN, RESOURCES["lbm"]["tasks"])
else:
    check_study_geometry(VARIANTS, STAGE_SECTIONS["voxelize"], RESOURCES["lbm"]["tasks"])
def _rev_frame():
    """Where the representative-volume cubes start and the image they must fit in:
    (origin, base edge, image) in µm, the image as [x0, y0, z0, x1, y1, z1] (the scan, the
    voxelize.region or the box), or None when the image is known only after the run (a
    shrinking box without a voxelize.region)."""
    region = None if IMAGE_STUDY else STAGE_SECTIONS["voxelize"]["region"]
    if IMAGE_STUDY:
        image = [0.0, 0.0, 0.0, *(n * SCAN.voxel_size for n in open_scan(SCAN).shape)]
    elif region:
        image = [float(v) for v in region]
    else:
        packing = next(iter(VARIANTS.values()))
        if _shrinking_stages(packing):
            return None
        image = [0.0, 0.0, 0.0, *map(float, packing["box"])]
    if FLOW_REGION:
        return (list(FLOW_REGION[:3]), min(FLOW_REGION[i + 3] - FLOW_REGION[i] for i in range(3)),
                image)
    return image[:3], min(image[i + 3] - image[i] for i in range(3)), image


def _rev_edges(frame):
    """The cube edges of the representative-volume study (subvolumes.rev_edges, or its
    default from the frame)."""
    edges = config["subvolumes"]["rev_edges"]
    if edges is not None:
        if edges and frame is None:
            raise ConfigError("subvolumes.rev_edges", edges, "[] or null when the packing "
                              "box shrinks (compaction mode box) and no voxelize.region "
                              "is given: the image is known only after the run")
        return [float(e) for e in edges]
    if frame is None:
        return []
    origin, base, image = frame
    factors = (0.5, 1.0, 2.0) if FLOW_REGION else (0.25, 0.5, 1.0)
    return [f * base for f in factors
            if all(o + f * base <= e + 1e-9 for o, e in zip(origin, image[3:]))]


def _rev_resolution():
    value = config["subvolumes"]["rev_resolution"]
    if value is None:
        return min(RESOLUTIONS, key=float)
    if _resolution_name(value) not in RESOLUTIONS:
        raise ConfigError("subvolumes.rev_resolution", value,
                          "null or one of the study's voxel sizes: " + ", ".join(RESOLUTIONS))
    return _resolution_name(value)


REV_FRAME = _rev_frame()
REV_RESOLUTION = _rev_resolution()
REV_EDGES = {_resolution_name(edge): edge for edge in _rev_edges(REV_FRAME)}


def rev_region(edge):
    """The representative-volume cube of edge ``edge`` (µm): [x0, y0, z0, x1, y1, z1]."""
    origin = REV_FRAME[0]
    return [*origin, *(o + float(edge) for o in origin)]


def _check_rev_geometry():
    """Every representative-volume cube must be imageable at REV_RESOLUTION, in every
    variant's box or in the scan, with at least 2 planes per LBM rank along each flow axis
    (errors keyed subvolumes.rev_edges)."""
    h = float(REV_RESOLUTION)
    planes = 2 * RESOURCES["lbm"]["tasks"]
    for name, edge in REV_EDGES.items():
        region = rev_region(edge)
        try:
            if IMAGE_STUDY:
                full = coarsened_shape(open_scan(SCAN).shape, SCAN_FACTORS[REV_RESOLUTION])
                lo, hi = region_voxels(region, h, full)
                counts = [b - a for a, b in zip(lo, hi)]
            else:
                for packing in VARIANTS.values():
                    grid, _ = whole_voxel_grid(packing["box"], h, [not w for w in packing["walls"]],
                                               region, STAGE_SECTIONS["voxelize"]["crop"])
                counts = list(grid.shape)
        except ConfigError as err:
            raise ConfigError("subvolumes.rev_edges", list(REV_EDGES.values()),
                              f"edges whose cubes {region} µm can be imaged at h = {h:g} µm "
                              f"(subvolumes.rev_resolution): {err.key} {err.allowed}") from None
        if any(counts["xyz".index(axis)] < planes for axis in FLOW_AXES):
            raise ConfigError("subvolumes.rev_edges", list(REV_EDGES.values()),
                              f"edges of at least {planes} voxels of h = {h:g} µm (2 per LBM "
                              f"rank); {name} µm gives {min(counts)}")


_check_rev_geometry()

if REPORT["render_resolution"] is None:
    RENDER_RESOLUTION = max(RESOLUTIONS, key=float)
elif _resolution_name(REPORT["render_resolution"]) in RESOLUTIONS:
    RENDER_RESOLUTION = _resolution_name(REPORT["render_resolution"])
else:
    raise ConfigError("report.render_resolution", REPORT["render_resolution"],
                      "null or one of voxelize.voxel_size: " + ", ".join(RESOLUTIONS))


# The one velocity field per variant the workflow keeps (lbm --flow): at the rendered
# resolution along the first flow axis; flow_AXIS.h5 holds it twice (the stage's arrays and
# the x-fastest copy of its .xdmf sidecar), 26 bytes per voxel before compression.
FLOW_FIELD_RESOLUTION = RENDER_RESOLUTION
FLOW_FIELD_AXIS = FLOW_AXES[0]


def _alternatives(values):
    return "|".join(re.escape(v) for v in values)


wildcard_constraints:
    study=re.escape(STUDY),
    edge=_alternatives(REV_EDGES) if REV_EDGES else "(?!)",
    variant=_alternatives(VARIANTS),
    resolution=_alternatives(RESOLUTIONS),
    axis=_alternatives(FLOW_AXES),
    scheme=_alternatives(COMPARED_BOUNCE_BACKS) if COMPARED_BOUNCE_BACKS else "(?!)",
    stage="voxelize|analysis|lbm|image",


# ---------------------------------------------------------------------------------------
# Helpers for the rules.
# ---------------------------------------------------------------------------------------
def script(name):
    """Path of a glue script in workflow/scripts/, for shell commands."""
    return str(Path(workflow.basedir) / "workflow" / "scripts" / name)


CHECKPOINTS = "checkpoints"


def checkpoint_file(job):
    """Where one job keeps its checkpoint: a folder of its own under checkpoints/, not a
    Snakemake output (those are deleted when a job fails; the checkpoint must outlive that).
    ``job`` is a format string of the job's wildcards, e.g. ``{study}/{variant}/pack``."""
    return lambda wildcards: f"{CHECKPOINTS}/{job.format(**wildcards)}/checkpoint.h5"


def resumable():
    """The command prefix running a stage with checkpoint and resume (scripts/resumable.py),
    for the params of a rule that also has ``ckpt=checkpoint_file(...)``."""
    return f"python {script('resumable.py')} --keep-root {CHECKPOINTS}"


def mpi_cores(rule):
    """Cores booked by one job of pack or permeability (MPI): ranks times threads per rank."""
    return RESOURCES[rule]["tasks"] * RESOURCES[rule]["threads_per_task"]


def numba_threads_per_rank(rule, threads, tasks):
    """threads_per_task, or fewer when Snakemake granted fewer cores than ranks x threads
    (--cores, or --resources tasks scaled the ranks down): never more than threads // tasks."""
    return max(1, min(RESOURCES[rule]["threads_per_task"], threads // tasks))


def all_targets():
    """Everything the report shows, for every variant, resolution and axis."""
    targets = [f"results/{STUDY}/summary.tsv", f"results/{STUDY}/plots/vs_resolution.png",
               f"results/{STUDY}/provenance.html", f"results/{STUDY}/packing_convergence.html"]
    if IMAGE_STUDY:  # no packing: no packing figures, renders or convergence table
        targets.remove(f"results/{STUDY}/packing_convergence.html")
    for variant in VARIANTS:
        base = f"results/{STUDY}/{variant}"
        targets.append(f"{base}/renders/pore_h{RENDER_RESOLUTION}.png")
        targets.append(f"{base}/renders/flow_h{FLOW_FIELD_RESOLUTION}_{FLOW_FIELD_AXIS}.png")
        if not IMAGE_STUDY:
            targets += [f"{base}/plots/size_distribution.png", f"{base}/plots/convergence.png",
                        f"{base}/renders/packing.png"]
        for h in RESOLUTIONS:
            targets.append(f"{base}/h{h}/slices.png")
            targets += [f"{base}/h{h}/plots/analysis_{figure}.png" for figure in ANALYSIS_FIGURES]
            targets += [f"{base}/h{h}/permeability_{axis}.json" for axis in FLOW_AXES]
            targets += [f"{base}/h{h}/bounce_back_{scheme}/permeability_{axis}.json"
                        for scheme in COMPARED_BOUNCE_BACKS for axis in FLOW_AXES]
    if REV_EDGES:
        targets.append(f"results/{STUDY}/plots/representative_volume.png")
    targets.append(f"results/{STUDY}/headline.html")
    return targets


def variant_labels(figure, **extra):
    return {"figure": figure, "variant": "{variant}", **extra}


def flow_image(wildcards):
    """The analysed image, or the flow sub-volume when subvolumes.flow is set."""
    name = "flow_image.h5" if FLOW_REGION else "image.h5"
    return f"results/{wildcards.study}/{wildcards.variant}/h{wildcards.resolution}/{name}"


def flow_region_option():
    """``--flow-region X0 Y0 Z0 X1 Y1 Z1`` for the report scripts, or nothing."""
    return f"--flow-region {' '.join(map(str, FLOW_REGION))}" if FLOW_REGION else ""


def rev_permeability(study, variant, edge, axis):
    """The permeability of the representative-volume cube of edge ``edge`` (a name of
    REV_EDGES): the flow run itself when the cube is the flow sub-volume (or, without one,
    the whole image), else the cube's own run."""
    region = rev_region(REV_EDGES[edge])
    whole = all(abs(r - e) < 1e-9 for r, e in zip(region, REV_FRAME[2]))
    base = f"results/{study}/{variant}/h{REV_RESOLUTION}"
    if (FLOW_REGION and all(abs(a - b) < 1e-9 for a, b in zip(region, FLOW_REGION))) or (
            not FLOW_REGION and whole):
        return f"{base}/permeability_{axis}.json"
    return f"{base}/rev{edge}/permeability_{axis}.json"


def rev_inputs(wildcards):
    """``variant:edge:axis`` -> the permeability JSON of that representative-volume cube."""
    return {f"{variant}:{edge}:{axis}": rev_permeability(wildcards.study, variant, edge, axis)
            for variant in VARIANTS for edge in REV_EDGES for axis in FLOW_AXES}


def summary_inputs(wildcards):
    """Per variant its packing (convergence state) and the exact surface of its spheres
    (when the images are the whole box) and, per resolution, the analysis table
    (which carries the image's voxel and continuum solid fractions) and the permeability
    along every axis, with every scheme of lbm.bounce_back."""
    inputs = {}
    for variant in VARIANTS:
        if not IMAGE_STUDY:
            inputs[f"packing:{variant}"] = f"results/{wildcards.study}/{variant}/packing.h5"
            if not STAGE_SECTIONS["voxelize"]["region"]:  # the image is the whole box
                inputs[f"surface:{variant}"] = f"results/{wildcards.study}/{variant}/continuum_surface.json"
        for h in RESOLUTIONS:
            base = f"results/{wildcards.study}/{variant}/h{h}"
            inputs[f"analysis:{variant}:{h}"] = f"{base}/analysis.json"
            for axis in FLOW_AXES:
                inputs[f"permeability:{variant}:{h}:{axis}"] = f"{base}/permeability_{axis}.json"
                for scheme in COMPARED_BOUNCE_BACKS:
                    inputs[f"permeability:{variant}:{h}:{axis}:{scheme}"] = (
                        f"{base}/bounce_back_{scheme}/permeability_{axis}.json")
    return inputs
