"""The ``analysis:`` section of a study config, validated on construction."""
from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, fields
from numbers import Real

from pipeline_common import ConfigError, known_keys_only

MEASURES = ("porosity", "connectivity", "minkowski", "s2", "chords", "psd", "types")


def _positive_or_none(key, value, what):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, Real) or not value > 0:
        raise ConfigError(f"analysis.{key}", value, f"null or a positive number ({what})")
    return float(value)


def _seconds(key, value) -> float:
    """A finite number of seconds >= 0 as a float."""
    try:
        seconds = float(value) if isinstance(value, Real) and not isinstance(value, bool) \
            else math.nan
    except OverflowError:                        # an int beyond the floats
        seconds = math.inf
    if not 0 <= seconds < math.inf:
        raise ConfigError(f"analysis.{key}", value, "null (no checkpoints within a blockwise "
                          "measure) or a finite number of seconds >= 0 (0: after every block)")
    return seconds


_UNITS = {"KiB": 2**10, "MiB": 2**20, "GiB": 2**30, "TiB": 2**40}
_MEMORY_ALLOWED = ("null, a size with a binary unit such as '8GiB' or '512MiB' "
                   f"(units {', '.join(_UNITS)}), or a positive number of MiB")


def memory_bytes(value) -> int | None:
    """The ``analysis.memory`` budget in bytes (None: the memory available at run time).

    Raises
    ------
    pipeline_common.ConfigError
        For anything but None, a positive number (MiB) or a string ``<number><unit>``.
    """
    if value is None:
        return None
    if isinstance(value, str):
        match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([KMGT]iB)\s*", value)
        if match and float(match.group(1)) > 0:
            return int(float(match.group(1)) * _UNITS[match.group(2)])
    elif not isinstance(value, bool) and isinstance(value, Real) and value > 0:
        return int(value * _UNITS["MiB"])
    raise ConfigError("analysis.memory", value, _MEMORY_ALLOWED)


@dataclass(frozen=True)
class AnalysisConfig:
    """Settings of the pore-space analysis (all lengths in µm).

    Attributes
    ----------
    measures : tuple of str
        Which measures to compute, any of ``MEASURES``; default all.
    connectivity : int
        Adjacency of the pore phase, 6 (faces) or 26 (faces, edges, corners); the solid
        gets the other one. Default 6.
    periodic : str or tuple of bool
        ``"auto"`` (default: the image's ``periodic`` attribute), or 3 booleans.
    s2_r_max : float or None
        Largest lag of S2, µm; default half the shortest image edge.
    s2_bin_width : float or None
        Radial bin width of S2, µm; default the voxel size.
    psd_bins : int
        Radius bins of the pore size distribution (0 to the largest inscribed radius).
    save_fields : bool
        Also store the local-thickness field in ``analysis.h5`` (large).
    memory_limit_gib : float or None
        Refuse to start when the estimate exceeds this (default: available memory).
    memory : str, float or None
        Memory budget: ``"8GiB"``, ``"512MiB"`` or a number of MiB (default: the memory
        available). The image is analysed in memory when that estimate fits the budget,
        otherwise block by block with blocks sized to it (:mod:`analysis.blockwise`).
    blockwise : str or bool
        ``"auto"`` (default: as the budget decides), ``true`` (always block by block) or
        ``false`` (never; refused when the in-memory estimate exceeds the budget).
    block : int or None
        Edge of the blocks in voxels (default: the largest multiple of the file's chunk
        edge that fits the budget).
    checkpoint_seconds : float or None
        Blockwise: seconds of wall time between checkpoints of the blocks a measure has
        done (:mod:`analysis.blockresume`; 0: after every block); None: none (a killed
        measure starts again from its first block). Default 60.
    """

    measures: tuple = MEASURES
    connectivity: int = 6
    periodic: object = "auto"
    s2_r_max: float | None = None
    s2_bin_width: float | None = None
    psd_bins: int = 50
    save_fields: bool = False
    memory_limit_gib: float | None = None
    memory: object = None
    blockwise: object = "auto"
    block: int | None = None
    checkpoint_seconds: float | None = 60.0

    def __post_init__(self):
        measures = self.measures
        if not isinstance(measures, (list, tuple, set, frozenset)) \
                or not all(isinstance(m, str) for m in measures) \
                or not measures or any(m not in MEASURES for m in measures):
            raise ConfigError("analysis.measures", measures,
                              f"a non-empty list drawn from {list(MEASURES)}")
        object.__setattr__(self, "measures", tuple(m for m in MEASURES if m in measures))
        if isinstance(self.connectivity, bool) or self.connectivity not in (6, 26):
            raise ConfigError("analysis.connectivity", self.connectivity, "6 or 26")
        periodic = self.periodic
        if periodic != "auto":
            if isinstance(periodic, bool):
                periodic = (periodic,) * 3
            if isinstance(periodic, str) or not hasattr(periodic, "__len__") \
                    or len(periodic) != 3 or not all(isinstance(p, bool) for p in periodic):
                raise ConfigError("analysis.periodic", self.periodic,
                                  '"auto", a boolean, or a list of 3 booleans (x, y, z)')
            object.__setattr__(self, "periodic", tuple(periodic))
        object.__setattr__(self, "s2_r_max", _positive_or_none("s2_r_max", self.s2_r_max, "µm"))
        object.__setattr__(self, "s2_bin_width",
                           _positive_or_none("s2_bin_width", self.s2_bin_width, "µm"))
        if isinstance(self.psd_bins, bool) or not isinstance(self.psd_bins, int) \
                or not 1 <= self.psd_bins <= 10000:
            raise ConfigError("analysis.psd_bins", self.psd_bins, "an integer from 1 to 10000")
        if not isinstance(self.save_fields, bool):
            raise ConfigError("analysis.save_fields", self.save_fields, "true or false")
        object.__setattr__(self, "memory_limit_gib", _positive_or_none(
            "memory_limit_gib", self.memory_limit_gib, "GiB"))
        memory_bytes(self.memory)
        if self.memory is not None and self.memory_limit_gib is not None:
            raise ConfigError("analysis.memory", self.memory,
                              "only one of analysis.memory and analysis.memory_limit_gib")
        if self.blockwise != "auto" and not isinstance(self.blockwise, bool):
            raise ConfigError("analysis.blockwise", self.blockwise, '"auto", true or false')
        if self.block is not None and (isinstance(self.block, bool)
                                       or not isinstance(self.block, int) or self.block < 2):
            raise ConfigError("analysis.block", self.block, "null or an integer >= 2 (voxels)")
        if self.checkpoint_seconds is not None:
            object.__setattr__(self, "checkpoint_seconds",
                               _seconds("checkpoint_seconds", self.checkpoint_seconds))

    @property
    def budget_bytes(self) -> int | None:
        """The memory budget in bytes, from ``memory`` or ``memory_limit_gib`` (None:
        the memory available when the run starts)."""
        if self.memory_limit_gib is not None:
            return int(self.memory_limit_gib * 2**30)
        return memory_bytes(self.memory)

    @classmethod
    def from_mapping(cls, mapping) -> AnalysisConfig:
        """Build from the ``analysis:`` section (a mapping, or None for all defaults).

        Raises
        ------
        pipeline_common.ConfigError
            For an unknown key (naming the allowed ones) or an invalid value.
        """
        return cls(**known_keys_only("analysis", mapping, [f.name for f in fields(cls)]))

    def to_dict(self) -> dict:
        """The resolved config as plain JSON-ready types."""
        out = asdict(self)
        out["measures"] = list(self.measures)
        if out["periodic"] != "auto":
            out["periodic"] = list(self.periodic)
        return out
