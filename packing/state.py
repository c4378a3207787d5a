"""The simulation state of a packing run: per-sphere arrays (:class:`State`), the initial
draw of radii and positions, and summaries of a state (solid fraction, radii against their
laws)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy import stats

from pipeline_common import check_memory

from .config import MASS_RULES, PackingConfig

#: A type that lost more than this fraction of its solid volume gets a warning.
VOLUME_WARNING = 0.01


@dataclass
class State:
    """Mutable per-sphere state of a run (positions, velocities, radii and status)."""

    x: np.ndarray
    v: np.ndarray
    r: np.ndarray
    r0: np.ndarray
    typ: np.ndarray
    inv_mass: np.ndarray
    frozen: np.ndarray
    streak: np.ndarray
    stuck: np.ndarray
    best_violation: np.ndarray
    f: np.ndarray
    max_sigma: np.ndarray
    own_sigma: np.ndarray
    converged: np.ndarray
    force_free: np.ndarray
    search_dir: np.ndarray
    ids: np.ndarray

    def arrays(self) -> dict:
        """Every per-sphere array, by field name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def assign(self, arrays: dict) -> None:
        """Replace the per-sphere arrays by ``arrays`` (name -> array)."""
        for name, values in arrays.items():
            setattr(self, name, values)

    def permute(self, order: np.ndarray) -> None:
        """Reorder every per-sphere array by ``order`` (``ids`` keeps the original index)."""
        self.assign({name: np.ascontiguousarray(values[order])
                     for name, values in self.arrays().items()})

    def take(self, index: np.ndarray) -> State:
        """A new state holding the spheres ``index`` (indices or a mask)."""
        return State(**{name: np.ascontiguousarray(values[index])
                        for name, values in self.arrays().items()})

    def extend(self, other: State) -> None:
        """Append the spheres of ``other``."""
        for name, values in self.arrays().items():
            setattr(self, name, np.concatenate([values, getattr(other, name)]))

    def creation_order(self) -> np.ndarray:
        """Permutation from the current order to the order the spheres were created in
        (type by type, as in the config)."""
        return np.argsort(self.ids, kind="stable")


def initial_state(cfg: PackingConfig, rng: np.random.Generator) -> tuple[State, State]:
    """Radii of every sphere drawn from its type's law; uniform random positions for the
    spheres present from the start.

    Returns
    -------
    present : State
        Spheres of the types no stage inserts.
    reservoir : State
        Spheres of inserted types, in creation order, waiting for their stage.
    """
    counts = cfg.counts()
    n = int(counts.sum())
    # positions, velocities, forces, lists (~40 pairs per sphere) and bookkeeping
    check_memory(n * (3 * 8 * 5 + 8 * 6 + 40 * 4 + 8), f"packing {n} spheres",
                 "reduce the number of spheres (types.*.count, n, number_density or "
                 "solid_fraction)")
    typ = np.repeat(np.arange(len(cfg.types), dtype=np.int32), counts)
    r = np.concatenate([t.radius.sample(rng, int(c)) for t, c in zip(cfg.types, counts)])
    inserted_t = np.zeros(len(cfg.types), dtype=bool)
    for stage in cfg.protocol:
        inserted_t[[b.type for b in stage.insert]] = True
    present = ~inserted_t[typ]
    x = np.zeros((n, 3))
    x[present] = rng.random((int(present.sum()), 3)) * np.asarray(cfg.box)
    exponent = np.array([MASS_RULES[t.mass] for t in cfg.types], dtype=float)
    mass = r ** exponent[typ]
    everything = State(x=x, v=np.zeros((n, 3)), r=r, r0=r.copy(), typ=typ,
                       inv_mass=1.0 / mass, frozen=np.zeros(n, dtype=bool),
                       streak=np.zeros(n, dtype=np.int64), stuck=np.zeros(n, dtype=np.int64),
                       best_violation=np.full(n, np.inf),
                       f=np.zeros((n, 3)), max_sigma=np.zeros(n), own_sigma=np.zeros(n),
                       converged=np.zeros(n, dtype=bool), force_free=np.zeros(n, dtype=bool),
                       search_dir=np.zeros((n, 3)), ids=np.arange(n))
    return everything.take(present), everything.take(~present)


def resolve_skin(cfg: PackingConfig, r: np.ndarray) -> float:
    """The Verlet skin in µm: the configured one, or 0.3 × the median radius."""
    return cfg.neighbour.skin if cfg.neighbour.skin is not None else 0.3 * float(np.median(r))


def solid_fraction(r: np.ndarray, box: np.ndarray) -> float:
    """Nominal solid fraction Σ V_i / V_box (overlaps counted twice)."""
    return float(np.sum(r ** 3) * 4.0 / 3.0 * np.pi / np.prod(box))


def size_report(cfg: PackingConfig, state: State) -> dict:
    """Radii against the requested laws, per type present: the relative change of the solid
    volume Σ r³ / Σ r₀³ − 1 and the largest and mean relative radius change |r/r₀ − 1| caused
    by the radius aid (r₀ the drawn radius, scaled along by a radius compaction), and the
    Kolmogorov–Smirnov distance between the radii and the law (radii scaled by a
    compaction count as changed there)."""
    out = {}
    for t_index, t in enumerate(cfg.types):
        mask = state.typ == t_index
        if not np.any(mask):
            continue
        r, r0 = state.r[mask], state.r0[mask]
        change = np.abs(r / r0 - 1.0)
        ks = stats.kstest(r, t.radius.cdf).statistic if mask.sum() > 1 else 0.0
        out[t.name] = {"volume_change": float(np.sum(r ** 3) / np.sum(r0 ** 3) - 1.0),
                       "max_relative_change": float(change.max()),
                       "mean_relative_change": float(change.mean()), "ks_distance": float(ks)}
    return out


def volume_warnings(report: dict, limit: float = VOLUME_WARNING) -> list[str]:
    """Warnings for the types of a :func:`size_report` that lost more than ``limit`` of
    their solid volume to radius changes."""
    return [f"{name} lost {-100 * entry['volume_change']:.1f} % of its solid volume to "
            f"radius changes" for name, entry in report.items()
            if entry["volume_change"] < -limit]
