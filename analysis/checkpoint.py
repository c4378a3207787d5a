"""Resumable analysis: each finished measure is kept in a partial file, reused by a rerun.

The measures of :func:`analysis.core.analyse` are independent of each other, so a run that
is killed halfway need not redo the finished ones. :func:`analyse_resumable` computes one
measure at a time (``analyse`` with that measure only) and writes each result atomically to
``.<output>.partial/<measure>.h5`` beside the output. A file there is reused only when its
key matches: the SHA-256 of the image, the resolved analysis config (but for the list of
measures) and the code (:func:`pipeline_common.versions`: its version, git commit, a digest
of uncommitted changes, and the versions of its dependencies). Another image, setting or
code: the measure is computed again; saved results of other code are named in one line
first. The caller removes the folder after the outputs are written (:func:`discard_partial`).

Partial file (``analysis-partial/1``): the single-measure :class:`AnalysisResult` as a tree
of groups (dataclasses, tuples, dicts), datasets (arrays, bit for bit) and JSON attributes
(scalars and strings; floats round-trip exactly); only the analysis result classes are
rebuilt from it (no pickle).
"""
from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import shutil
import sys
import time
from pathlib import Path

import h5py
import hdf5plugin
import numpy as np

from pipeline_common import (
    AtomicHDF5,
    CodeVersion,
    ProgressLine,
    check_disk,
    check_memory,
    checked_dataset,
    code_version,
    read_dataset,
    versions,
)

from .config import AnalysisConfig
from .core import AnalysisResult, analyse, applicable, memory_estimate

PARTIAL_FORMAT = "analysis-partial/1"
_COMPRESS_BYTES = 1 << 20  # arrays at least this large are LZ4-compressed in partial files


def partial_folder(output) -> Path:
    """Where the partial results of the run writing ``output`` are kept."""
    output = Path(output)
    return output.with_name(f".{output.name}.partial")


def run_key(image_sha256: str, config: AnalysisConfig, blockwise: bool = False) -> str:
    """What a partial result must match to be reused: the image, the config (which other
    measures are selected and how often the blocks are checkpointed aside: a measure does
    not depend on them), the code versions and whether it was computed block by block (S2
    and the PSD mean agree with the in-memory ones to rounding, not bit for bit, so the two
    are not mixed)."""
    settings = {k: v for k, v in config.to_dict().items()
                if k not in ("measures", "checkpoint_seconds")}
    identity = {"image": image_sha256, "config": settings, "versions": versions()}
    if blockwise:
        identity["mode"] = "blockwise"
    text = json.dumps(identity, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# ---------------------------------------------------------------------------------------
# A result object as an HDF5 tree, and back.
# ---------------------------------------------------------------------------------------
def _store(group: h5py.Group, name: str, value) -> None:
    if isinstance(value, np.ndarray):
        big = value.nbytes >= _COMPRESS_BYTES
        checked_dataset(group, name, value, **(hdf5plugin.LZ4() if big else {}))
    elif dataclasses.is_dataclass(value):
        child = group.create_group(name)
        child.attrs["__class__"] = f"{type(value).__module__}:{type(value).__qualname__}"
        for f in dataclasses.fields(value):
            _store(child, f.name, getattr(value, f.name))
    elif isinstance(value, (tuple, list)) and any(
            isinstance(v, np.ndarray) or dataclasses.is_dataclass(v) for v in value):
        child = group.create_group(name)
        child.attrs["__sequence__"] = len(value)
        for i, item in enumerate(value):
            _store(child, str(i), item)
    else:
        group.attrs[name] = json.dumps(_plain(value))


def _plain(value):
    """Scalars, strings, tuples, lists and dicts as JSON types (tuples tagged)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return {"__tuple__": [_plain(v) for v in value]}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def _unplain(value):
    if isinstance(value, dict):
        if set(value) == {"__tuple__"}:
            return tuple(_unplain(v) for v in value["__tuple__"])
        return {k: _unplain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unplain(v) for v in value]
    return value


def _result_class(name: str):
    module, _, qualname = name.partition(":")
    if module != "analysis" and not module.startswith("analysis."):
        raise ValueError(f"class {name} is not an analysis result")
    cls = getattr(importlib.import_module(module), qualname)
    if not dataclasses.is_dataclass(cls):
        raise ValueError(f"{name} is not a result dataclass")
    return cls


def _load(node, path):
    if isinstance(node, h5py.Dataset):
        return read_dataset(node, path)
    children = {k: _load(v, path) for k, v in node.items()}
    children.update({k: _unplain(json.loads(v)) for k, v in node.attrs.items()
                     if not k.startswith("__")})
    if "__sequence__" in node.attrs:
        return tuple(children[str(i)] for i in range(int(node.attrs["__sequence__"])))
    if "__class__" in node.attrs:
        return _result_class(node.attrs["__class__"])(**children)
    return children


def save_measure(folder, key: str, measure: str, result: AnalysisResult) -> Path:
    """Write the single-measure ``result`` to ``folder/<measure>.h5`` atomically."""
    path = Path(folder) / f"{measure}.h5"
    with AtomicHDF5(path) as f:
        f.attrs["format"] = PARTIAL_FORMAT
        f.attrs["key"] = key
        f.attrs["measure"] = measure
        f.attrs["code"] = json.dumps(dataclasses.asdict(code_version()))
        _store(f, "result", dataclasses.replace(result, config=None))
    return path


def load_measure(folder, key: str, measure: str, config: AnalysisConfig) -> AnalysisResult | None:
    """The saved result of ``measure``, or None if absent, of another key, or unreadable."""
    path = Path(folder) / f"{measure}.h5"
    if not path.exists():
        return None
    try:
        with h5py.File(path, "r") as f:
            if (f.attrs.get("format"), f.attrs.get("key"), f.attrs.get("measure")) != (
                    PARTIAL_FORMAT, key, measure):
                return None
            result = _load(f["result"], path)
    except (OSError, KeyError, TypeError, ValueError):  # truncated, damaged (InputFileError
        # is a ValueError) or foreign: compute again
        return None
    return dataclasses.replace(result, config=config)


def other_code(folder, key: str, measures) -> dict[str, str]:
    """The saved partial results in ``folder`` of another ``key`` made by other code than
    this process's, as ``{measure: description of that code}`` ("unrecorded" for files
    without a code record)."""
    current = dataclasses.asdict(code_version())
    found = {}
    for measure in measures:
        path = Path(folder) / f"{measure}.h5"
        if not path.exists():
            continue
        try:
            with h5py.File(path, "r") as f:
                saved_key = f.attrs.get("key")
                saved = json.loads(f.attrs["code"]) if "code" in f.attrs else None
        except (OSError, ValueError):  # unreadable: load_measure refuses it anyway
            continue
        if saved_key != key and saved != current:
            try:
                found[measure] = CodeVersion(**saved).describe()
            except TypeError:  # no record (written before it existed) or another layout
                found[measure] = "unrecorded"
    return found


def say_if_other_code(folder, key: str, measures, progress) -> None:
    """One line on ``progress`` (if not None) naming the saved partial results in ``folder``
    that other code made (:func:`other_code`): they are computed again."""
    stale = other_code(folder, key, measures)
    if stale and progress is not None:
        print(f"analysis: the saved partial results of {', '.join(stale)} were made by other "
              f"code ({'; '.join(sorted(set(stale.values())))}; this run: "
              f"{code_version().describe()}): computing them again", file=progress, flush=True)


def discard_partial(output) -> None:
    """Remove the partial results of the run writing ``output`` (after its outputs exist)."""
    shutil.rmtree(partial_folder(output), ignore_errors=True)


def _merge(config: AnalysisConfig, results: dict) -> AnalysisResult:
    """One result with every measure, as :func:`analyse` with the whole config returns it."""
    first = results[config.measures[0]]
    seconds = {name: results[name].seconds[name] for name in config.measures}
    return dataclasses.replace(first, config=config, seconds=seconds,
                               **{name: getattr(results[name], name) for name in config.measures})


def analyse_resumable(image, config: AnalysisConfig, output, *, progress=sys.stderr,
                      fresh=False) -> AnalysisResult:
    """:func:`analysis.core.analyse`, reusing the measures a killed run already finished.

    Parameters
    ----------
    image : voxelize.io.VoxelImage
        With ``attrs["image_sha256"]`` (the key of the partial results).
    config : AnalysisConfig
    output : path
        The output the run will write; the partial results go beside it.
    progress : file-like or None
        Where the progress line goes.
    fresh : bool
        Ignore (and replace) partial results.

    Returns
    -------
    AnalysisResult
        Equal to ``analyse(image, config)`` (measure timings aside).

    Raises
    ------
    pipeline_common.ResourceError
        Before any work, if the memory estimate exceeds the limit or the partial results
        would not fit on the disk.
    pipeline_common.ConfigError
        Before any work, if no configured measure is defined on the image.
    """
    periodic = image.periodic if config.periodic == "auto" else config.periodic
    full_config = config
    config, skipped = applicable(image.labels, periodic, config, float(image.voxel_size))
    estimate = memory_estimate(image.labels.shape, config, periodic, float(image.voxel_size))
    check_memory(estimate["peak"], f"analysis of a {image.labels.shape} image",
                 "drop measures from analysis.measures (psd and s2 need the most) or "
                 "analyse a sub-volume", limit_bytes=config.budget_bytes)
    folder = partial_folder(output)
    if "psd" in config.measures:  # its two float fields are the bulk of the partial results
        check_disk(2 * 4 * image.labels.size, folder, "the partial results of the analysis",
                   "free disk space beside the output, or drop psd from analysis.measures")
    key = run_key(image.attrs["image_sha256"], config)
    if not fresh:
        say_if_other_code(folder, key, config.measures, progress)
    line = ProgressLine("analysis", total=len(config.measures), unit="measures", interval=0,
                        stream=progress)
    results = {}
    for done, name in enumerate(config.measures):
        start = time.perf_counter()
        saved = None if fresh else load_measure(folder, key, name, config)
        if saved is None:
            results[name] = analyse(image, dataclasses.replace(config, measures=(name,)),
                                    progress=None)
            save_measure(folder, key, name, results[name])
        else:
            results[name] = saved
        line.update(done + 1, force=True, measure=name, reused=int(saved is not None),
                    seconds=time.perf_counter() - start)
    return dataclasses.replace(_merge(config, results), config=full_config, skipped=skipped)
