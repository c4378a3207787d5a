"""One protocol stage of a packing run: damped dynamics on the spheres this rank owns, the
stage's aids (random search forces, radius changes, freezing, compaction), its
termination rule and history; :meth:`Stage.counters`, :meth:`Stage.local_arrays` and
:meth:`Stage.restore` save and take up a stage mid-way (:mod:`packing.checkpoint`)."""
from __future__ import annotations

import logging

import numpy as np

from pipeline_common import ConfigError, ProgressLine

from . import _kernels, _kernels_stage, communication, neighbours
from .config import PackingConfig, check_box
from .halo import Halo, LocalSpheres, localize
from .partition import Partition, balance, imbalance, work
from .state import State

log = logging.getLogger("packing")

#: Verlet builds between two spatial sorts of the spheres.
SORT_EVERY = 8

#: History quantities recorded per stage (``/history/<stage>/<name>``).
HISTORY_FIELDS = ("step", "converged_fraction", "max_overlap", "kinetic_energy",
                  "solid_fraction", "rattlers", "frozen", "rebuilds")

#: Verlet-list arrays stored in a checkpoint, per rank (the rest of the list is scalars).
NLIST_ARRAYS = ("start", "nbr", "x_build", "r_build", "own_counts")
#: Halo arrays stored in a checkpoint, per rank.
HALO_ARRAYS = ("send_index", "send_counts", "recv_counts", "source")

#: Rebalance the domains at a list build once the ranks' work (max / mean) exceeds this.
REBALANCE_AT = 1.05

#: Radius aid: a sphere is stuck when its own violation has not fallen by this fraction of
#: its lowest value for STUCK_RELAXATIONS relaxation times (and ``radius_patience`` steps).
STUCK_IMPROVEMENT = 0.01
STUCK_RELAXATIONS = 3.0
#: A changed radius leaves every pair at least this fraction of the window from its edge.
ROOM_MARGIN = 0.1
#: Steps between two compensation passes of the radius aid (each makes up to this many
#: steps' worth of growth): the room pass over a compensating type then costs 1/this.
COMPENSATE_EVERY = 10
#: Passes of the kinematic volume return at a stage end (per kind: re-growth, compensation);
#: it stops earlier once a pass adds less than VOLUME_TOLERANCE of the solid volume.
VOLUME_PASSES = 30
VOLUME_TOLERANCE = 1e-5


class Stage:
    """Runs one protocol stage on a :class:`State` (and the run's box, changed in place by
    box compaction), on the spheres this rank owns.

    ``state`` holds this rank's spheres (any of them at the start: the first list build
    sends each to its owner); the stage keeps it distributed. ``on_step(stage)`` is called
    after every step, once the forces of the new positions are known: the run writes its
    checkpoints there.
    """

    def __init__(self, cfg: PackingConfig, index: int, state: State, box: np.ndarray,
                 skin: float, comm, progress_stream, log_interval: float, on_step):
        stage = cfg.protocol[index]
        self.cfg, self.index, self.stage, self.state = cfg, index, stage, state
        self.box, self.skin, self.comm, self.on_step = box, skin, comm, on_step
        p = stage.params
        self.sigma_max_t = np.array(stage.sigma_max, dtype=float)
        self.k_t = np.array(stage.k, dtype=float)
        self.require_contact_t = np.array([t.require_contact for t in cfg.types], dtype=np.bool_)
        self.mobile_t = np.array(stage.mobile, dtype=np.bool_)
        self.gravity = np.array(stage.gravity, dtype=float)
        self.gravity_t = np.array(stage.gravity_types, dtype=np.bool_)
        self.has_gravity = bool(np.any(self.gravity != 0) and np.any(self.gravity_t))
        self.attach_t = np.array(stage.attach_to, dtype=np.bool_)
        self.has_attach = bool(self.attach_t.any())
        self.periodic = np.asarray(cfg.periodic, dtype=np.bool_)
        self.law = _kernels.FORCE_LAWS.index(p.force_law)
        self.attraction = p.attraction_range if p.attraction_range is not None else skin
        self.cap = p.max_displacement * skin
        self.n_total = int(communication.total(comm, state.r.size)[0])
        neg_r_min, inv_mass_max = communication.largest(comm, -np.min(state.r, initial=np.inf),
                                                        np.max(state.inv_mass, initial=0.0))
        # stiffness scale k·ℓ_min against the smallest mass sets the fastest contact frequency
        k_ell = float(self.k_t.max()) * 2.0 * float(-neg_r_min)
        m_min = float(1.0 / inv_mass_max)
        omega = np.sqrt(k_ell / m_min)
        self.dt = p.dt if p.dt is not None else 0.1 / omega
        self.damping = p.damping if p.damping is not None else 0.5 * omega
        self.volume = float(np.prod(self.box))
        # the step limit bounds a converging or settling stage, it does not predict its end:
        # an ETA only for a stage that runs a fixed number of steps
        self.fixed_length = p.until == "max_steps"
        self.progress = ProgressLine(f"packing[{stage.name}]",
                                     total=p.max_steps if self.fixed_length else None,
                                     interval=log_interval, logger=log,
                                     stream=progress_stream if comm.Get_rank() == 0 else None)
        self.history = {name: [] for name in HISTORY_FIELDS}
        self.rebuilds = 0
        self.partition = self.local = self.nlist = None
        self.local_kinetic = 0.0
        self.compaction = stage.compaction
        self.densest = self.compaction is not None and self.compaction.densest
        # densest: relax first (the start is the first candidate), then compact in steps
        self.compacted = self.compaction is None or self.densest
        self.target = None if self.compaction is None else (
            self.solid_fraction() if self.densest else self.compaction.target_solid_fraction)
        self.increment = None if not self.densest else self.compaction.increment
        self.refinements_left = None if not self.densest else self.compaction.refinements
        self.densest_fraction = self.densest_step = self.densest_box = self.failure = None
        self.snapshot = None  # the densest converged state so far (this rank's spheres)
        self.scale_since_build = 1.0
        self.shift = np.empty(0)  # each owned sphere's displacement since the list build
        self.step, self.best, self.best_step, self.kinetic = 0, -1.0, 0, 0.0
        # the radius aid's gate: the highest converged fraction of the relaxation so far,
        # its step, and how many steps the aid has been open (the fraction stalled)
        self.aid_best, self.aid_best_step, self.aid_steps = -1.0, 0, 0
        self.first_step = 0
        self.relaxation_start = None  # run step the termination rule last (re)started at
        if self.compaction is not None and not self.densest:
            self.check_compaction_target()

    # ----------------------------------------------------------------- global values
    def solid_fraction(self) -> float:
        """Nominal solid fraction of all ranks' spheres (:func:`solid_fraction`)."""
        return float(communication.total(self.comm, np.sum(self.state.r ** 3))[0]
                     * 4.0 / 3.0 * np.pi / np.prod(self.box))

    def r_max(self) -> float:
        """The largest radius on any rank."""
        return float(communication.largest(self.comm, np.max(self.state.r, initial=0.0))[0])

    def grid_levels(self) -> int:
        """Grid levels of the current lists (the most on any rank)."""
        return int(communication.largest(self.comm, self.nlist.n_levels)[0])

    # ----------------------------------------------------------------- set-up helpers
    def settle_reference(self) -> float:
        """µm per step that ``settle_speed`` is a fraction of: the displacement cap, or the
        damped free-fall step |g|·dt/γ if gravity acts and that is smaller."""
        if self.has_gravity and self.damping > 0:
            fall = float(np.linalg.norm(self.gravity)) * self.dt / self.damping
            return min(self.cap, fall)
        return self.cap

    def check_compaction_target(self):
        """Refuse a compaction whose final box or radii break the minimum-image rule."""
        c = self.compaction
        ratio = self.target / self.solid_fraction()
        key = f"packing.protocol[{self.index}].compaction.target_solid_fraction"
        r_max = self.r_max()
        if c.mode == "radii":
            check_box(self.box, self.periodic, r_max * max(ratio, 1.0) ** (1 / 3),
                      self.skin, key, c.target_solid_fraction)
        else:
            axes = np.asarray(c.axes)
            final = np.where(axes, self.box * min(1.0 / ratio, 1.0) ** (1 / axes.sum()),
                             self.box)
            check_box(final, self.periodic, r_max, self.skin, key, c.target_solid_fraction)

    # ----------------------------------------------------------------- per step
    def rebalance_needed(self) -> bool:
        """Whether the ranks' work (Verlet partners + 1 per owned sphere) is out of balance
        (collective; at the stage start, before any list, always)."""
        if self.local is None:
            return True
        weight = work(self.local.nlist, self.state.r.size)
        return imbalance(self.comm, float(weight.sum())) > REBALANCE_AT

    def rebuild(self):
        """Rebalance the domains if needed, send every sphere to its owner, and build the
        halo and the local Verlet list; every ``SORT_EVERY`` builds first sort the owned
        spheres by cell, so that neighbours stay close in memory (collective)."""
        s, nb, comm = self.state, self.cfg.neighbour, self.comm
        n = s.r.size
        carried = s.arrays()
        if self.local is not None:
            carried["capacity_hint"] = self.local.nlist.own_counts[:n]
        if self.rebalance_needed():
            weight = np.ones(n) if self.local is None else work(self.local.nlist, n)
            self.partition = balance(comm, s.x, weight, self.box)
        moved = communication.migrate(comm, self.partition.owner(s.x), carried, order_by=None)
        hint = moved.pop("capacity_hint", None)
        s.assign(moved)
        if self.rebuilds % SORT_EVERY == 0 and s.r.size:
            order = neighbours.spatial_order(s.x, s.r, self.box, self.periodic, self.skin,
                                             nb.grid, nb.level_ratio)
            s.permute(order)
            hint = None if hint is None else hint[order]
        self.local = localize(comm, self.partition, s.x, s.r, s.typ, self.box,
                              self.periodic, self.skin, nb.grid, nb.level_ratio,
                              capacity_hint=hint)
        self.attach_local()
        self.rebuilds += 1
        self.scale_since_build = 1.0
        self.update_moving()

    def attach_local(self):
        """Make the state's positions, radii and force outputs views of the owned rows of
        the local arrays (owned + ghosts) that the kernels work on."""
        s, local = self.state, self.local
        n, n_local = s.r.size, local.x.shape[0]
        self.nlist = local.nlist
        self.forces_out = (np.zeros((n_local, 3)), np.zeros(n_local), np.zeros(n_local),
                           np.zeros(n_local, dtype=np.bool_), np.zeros(n_local, dtype=np.bool_))
        owned = (s.f, s.max_sigma, s.own_sigma, s.converged, s.force_free)
        for out, values in zip(self.forces_out, owned):
            out[:n] = values
        s.f, s.max_sigma, s.own_sigma, s.converged, s.force_free = (
            out[:n] for out in self.forces_out)
        s.x, s.r = local.x[:n], local.r[:n]
        self.needs_direction = np.zeros(n, dtype=np.bool_)
        self.shrinking = np.zeros(n, dtype=np.bool_)

    def compute_forces(self):
        """Forces (window, walls, gravity), overlaps and convergence flags (with the stage's
        ``attach_to`` requirement) at the current positions; global totals (collective)."""
        s, p, nl, local = self.state, self.stage.params, self.nlist, self.local
        f, max_sigma, own_sigma, converged, force_free = self.forces_out
        _kernels.forces(local.x, local.r, local.typ, self.sigma_max_t, self.k_t,
                        self.require_contact_t, nl.start, nl.nbr, self.box, self.periodic,
                        self.law, self.attraction, p.contact_tolerance, p.window_push, f,
                        max_sigma, own_sigma, converged, force_free)
        if self.has_attach:
            _kernels_stage.require_partner_types(
                local.x, local.r, local.typ, nl.start, nl.nbr, self.box, self.periodic,
                self.attach_t, p.contact_tolerance, converged)
        if self.has_gravity:
            _kernels_stage.add_gravity(s.f, s.inv_mass, s.typ, self.gravity_t, self.gravity,
                                       s.force_free)
        totals = communication.step_totals(self.comm, s.converged, s.max_sigma, self.local_kinetic,
                                           0.0)
        self.n_converged, self.max_overlap = totals.n_converged, totals.max_overlap
        self.kinetic = totals.kinetic_energy

    def update_moving(self):
        """Which spheres the integrator moves: mobile types, not frozen (collective: the
        moving mass is global)."""
        s = self.state
        moving = self.mobile_t[s.typ] & ~s.frozen
        self.moving = moving.view(np.uint8)
        self.moving_mass = float(communication.total(self.comm,
                                                     np.sum(1.0 / s.inv_mass[moving]))[0])

    def apply_aids(self):
        """Random search forces, radius changes and freezing, from this step's state.

        Fresh search directions are drawn by sphere id and global step
        (:func:`packing._kernels_stage.search_directions`), so they do not depend on the
        number of ranks."""
        s, p = self.state, self.stage.params
        # an idle sphere's terminal speed (force / (m γ)) = random_force × cap per step
        force_per_mass = p.random_force * self.cap / self.dt * self.damping
        needing = _kernels.idle_search(s.f, s.force_free, s.converged, self.moving,
                                       s.inv_mass, force_per_mass, s.search_dir,
                                       self.needs_direction)
        if needing:
            fresh = np.flatnonzero(self.needs_direction)
            direction = np.empty((fresh.size, 3))
            _kernels_stage.search_directions(s.ids[fresh], self.cfg.seed,
                                             self.first_step + self.step, direction)
            s.search_dir[fresh] = direction
            s.f[fresh] += (force_per_mass / s.inv_mass[fresh])[:, None] * direction
        if p.radius_rate > 0:
            self.change_radii()
        if p.freeze_after > 0:
            s.streak = np.where(s.converged, s.streak + 1, 0)
            s.frozen = (s.frozen | (s.streak >= p.freeze_after)) & s.force_free
            self.update_moving()

    def radius_room(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Room and own room (:func:`packing._kernels.radius_room`) of the owned spheres
        ``rows``."""
        room, own_room = np.empty(rows.size), np.empty(rows.size)
        local, nl = self.local, self.nlist
        _kernels.radius_room(local.x, local.r, local.typ, self.sigma_max_t, nl.start, nl.nbr,
                             self.box, self.periodic, rows, ROOM_MARGIN, room, own_room)
        return room, own_room

    def volume_deficit(self, drawn_always: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Per type, the solid volume (in r³) the radius aid took, Σ (r₀³ − r³), and the
        drawn Σ r₀³ (collective).

        The deficit sums only the spheres whose radius differs from r₀ (the others add
        exactly 0, so the sum is the same to the bit); the drawn volume is summed only where
        some type has a deficit, or if ``drawn_always`` (else zeros: a step then compensates
        nothing). At 10⁵ spheres the two full sums of cubes took as long as a step's force
        pass."""
        s, n_types = self.state, len(self.cfg.types)
        changed = np.flatnonzero(s.r != s.r0)
        deficit = communication.total(self.comm, *np.bincount(
            s.typ[changed], s.r0[changed] ** 3 - s.r[changed] ** 3, minlength=n_types))
        if not (drawn_always or np.any(deficit > 0)):
            return deficit, np.zeros(n_types)
        drawn = communication.total(self.comm, *np.bincount(s.typ, s.r0 ** 3,
                                                            minlength=n_types))
        return deficit, drawn

    def aid_open(self) -> bool:
        """Whether stuck spheres may shrink this step: the stage has reached its compaction
        target, some sphere is unconverged, and the converged fraction has not risen by more than
        ``stagnation_tolerance`` for ``radius_patience`` steps (the same on every rank).
        Until a stall the run follows the trajectory it would have without the aid."""
        p = self.stage.params
        if not self.compacted or self.n_converged == self.n_total:
            return False
        fraction = self.n_converged / self.n_total
        if fraction > self.aid_best + p.stagnation_tolerance:
            self.aid_best, self.aid_best_step = fraction, self.step
        return self.step - self.aid_best_step >= p.radius_patience

    def change_radii(self):
        """The radius aid of one step: every sphere's stuck count is kept up
        (:func:`packing._kernels.track_stuck`), and while the stage is stalled
        (:meth:`aid_open`) the stuck ones shrink; every ``COMPENSATE_EVERY`` steps, while a
        type lacks volume, its spheres without a violation of their own grow within their
        room (shrunk ones back to r₀, the others up to the bound), together by at most the
        deficit, each by at most ``COMPENSATE_EVERY`` steps' ``radius_rate``
        (:func:`packing._kernels.resize`). The room pass runs only over the spheres that
        change."""
        s, p = self.state, self.stage.params
        _kernels.track_stuck(s.own_sigma, self.sigma_max_t, s.typ, s.converged, self.moving,
                             s.r0, s.inv_mass, self.k_t, self.dt, self.damping,
                             p.radius_patience, STUCK_RELAXATIONS, STUCK_IMPROVEMENT,
                             s.best_violation, s.stuck, self.shrinking)
        if self.aid_open():
            self.aid_steps += 1
        else:
            self.shrinking[:] = False
        compensate = np.zeros(len(self.cfg.types))
        if (self.first_step + self.step) % COMPENSATE_EVERY == 0:
            deficit, drawn = self.volume_deficit()
            # all of a type growing by (1 + c) would add about 3 c Σ r³: c ≤ deficit / (3 Σ r³)
            compensate = np.minimum(COMPENSATE_EVERY * p.radius_rate, np.divide(
                np.maximum(deficit, 0.0), 3.0 * drawn, out=compensate, where=drawn > 0))
        changing = self.shrinking
        if np.any(compensate > 0):
            violating = ~s.converged & (s.own_sigma > self.sigma_max_t[s.typ])
            changing = changing | (self.moving.view(bool) & ~violating
                                   & (compensate[s.typ] > 0)
                                   & (s.r < s.r0 * (1 + p.radius_bound)))
        rows = np.flatnonzero(changing)
        if rows.size:
            _kernels.resize(rows, self.radius_room(rows)[1], self.shrinking, s.r, s.r0, s.typ,
                            p.radius_rate, p.radius_bound, compensate)

    def give_volume_back(self):
        """At the stage end, return to each type the solid volume the radius aid took
        (collective): shrunk spheres re-grow, then, if a type still lacks volume, its other
        converged spheres grow. Each pass grows a sphere by half its room (so that two
        growing partners stay inside their windows), a type by at most its deficit, a
        radius at most to r₀ (re-growth) or (1 + ``radius_bound``)·r₀ (compensation) and by
        less than half the skin since the last list build (so no pair outside the list can
        meet). Kinematic: no step is taken; the forces are recomputed at the end."""
        s, bound = self.state, self.stage.params.radius_bound
        n_types = len(self.cfg.types)
        self.rebuild()
        for regrow in (True, False):
            for _ in range(VOLUME_PASSES):
                moving = self.moving.view(bool)
                deficit, drawn = self.volume_deficit(drawn_always=True)
                if regrow:
                    rows = np.flatnonzero(moving & (s.r < s.r0))
                    limit = s.r0[rows]
                else:
                    rows = np.flatnonzero(moving & s.converged & (deficit[s.typ] > 0)
                                          & (s.r < s.r0 * (1 + bound)))
                    limit = s.r0[rows] * (1 + bound)
                r, n = s.r[rows], s.r.size
                room = self.radius_room(rows)[0]
                limit = np.minimum(limit, self.nlist.r_build[:n][rows] + 0.45 * self.skin)
                grown = np.clip(r + 0.5 * (room - r), r, np.maximum(limit, r))
                # at most each type's deficit (convexity: a share of Δr adds no more)
                added = communication.total(self.comm, *np.bincount(
                    s.typ[rows], grown ** 3 - r ** 3, minlength=n_types))
                share = np.divide(np.maximum(deficit, 0.0), added, out=np.ones(n_types),
                                  where=added > 0)
                grown = r + (grown - r) * np.minimum(share, 1.0)[s.typ[rows]]
                change = float(communication.total(self.comm, np.sum(grown ** 3 - r ** 3))[0])
                s.r[rows] = grown
                self.local.halo.update(self.local.r)
                if communication.largest(self.comm, np.max(s.r - self.nlist.r_build[:n],
                                                           initial=0.0))[0] > 0.2 * self.skin:
                    self.rebuild()
                if change <= VOLUME_TOLERANCE * drawn.sum():
                    break
        self.compute_forces()

    def keep_inside_walls(self):
        """Clamp centres to [0, L] on wall axes (the wall force keeps them there in all but
        extreme loads; this makes it a guarantee)."""
        x = self.state.x
        for axis in np.flatnonzero(~self.periodic):
            np.clip(x[:, axis], 0.0, self.box[axis], out=x[:, axis])

    def compact(self):
        """One compaction step toward the target solid fraction (collective).

        A box shrink accumulates in ``scale_since_build``, which the rebuild test charges
        to the spheres (:func:`packing._kernels.largest_two_closures`). The ghosts' new
        positions and radii arrive with the next halo update.
        """
        c, s = self.compaction, self.state
        phi = self.solid_fraction()
        if c.mode == "radii":
            factor = min(1.0 + c.rate, (self.target / phi) ** (1 / 3))
            if factor > 1.0:
                s.r *= factor
                s.r0 *= factor
            self.compacted = bool(factor < 1.0 + c.rate)
        else:
            axes = np.asarray(c.axes)
            factor = max(1.0 - c.rate, (phi / self.target) ** (1 / axes.sum()))
            if factor < 1.0:
                self.box[axes] *= factor
                s.x[:, axes] *= factor
                self.nlist.x_build[:, axes] *= factor
                self.partition = self.partition.scaled(np.where(axes, factor, 1.0))
                self.scale_since_build *= factor
                self.volume = float(np.prod(self.box))
            self.compacted = bool(factor > 1.0 - c.rate)
        if self.compacted:  # the termination rule and the radius aid's gate start now
            self.best, self.best_step = -1.0, self.step + 1
            self.aid_best, self.aid_best_step = -1.0, self.step + 1
            self.relaxation_start = self.first_step + self.step + 1
            log.info("stage %s reached solid fraction %.4f after %d steps", self.stage.name,
                     self.solid_fraction(), self.step + 1)

    def rms_step(self) -> float:
        """Mass-weighted RMS displacement per step of the moving spheres (µm)."""
        if self.moving_mass <= 0:
            return 0.0
        return float(np.sqrt(2.0 * self.kinetic / self.moving_mass)) * self.dt

    def record(self, step):
        """Append the step's global diagnostics to the history (collective)."""
        s = self.state
        volume, rattlers, frozen = communication.total(
            self.comm, np.sum(s.r ** 3),
            np.count_nonzero(s.max_sigma <= -self.stage.params.contact_tolerance),
            np.count_nonzero(s.frozen))
        values = (step, self.n_converged / self.n_total, self.max_overlap, self.kinetic,
                  float(volume * 4.0 / 3.0 * np.pi / np.prod(self.box)), int(rattlers),
                  int(frozen), self.rebuilds)
        for name, value in zip(HISTORY_FIELDS, values):
            self.history[name].append(value)

    def report_progress(self, force: bool = False) -> None:
        """A progress line (at most every ``log_interval`` s unless ``force``): steps, rate
        and, for a stage of a fixed step count, the step limit and ETA; for a converging or
        settling stage the limit as ``step_limit``, without an ETA."""
        limit = {} if self.fixed_length else {"step_limit": self.stage.params.max_steps}
        self.progress.update(self.step, force=force, **limit,
                             converged=self.n_converged / self.n_total,
                             max_overlap=self.max_overlap)

    def terminated(self) -> str | None:
        """The reason to stop now under the stage's rule, or None (the same on every rank:
        it reads global values only). A ``max`` compaction goes on compacting after a
        converged relaxation and backs off after a failed one (:meth:`compact_further`,
        :meth:`back_off`); it ends ``densest``, on the densest converged state."""
        p = self.stage.params
        if self.compacted and p.until == "converged":
            fraction = self.n_converged / self.n_total
            if self.n_converged == self.n_total:
                if not self.densest:
                    return "converged"
                if not self.compact_further():
                    return "densest"
            elif fraction > self.best + p.stagnation_tolerance:
                self.best, self.best_step = fraction, self.step
            elif p.stagnation_window and self.step - self.best_step >= p.stagnation_window:
                if not self.densest or not self.back_off():
                    return "densest" if self.snapshot is not None else "stagnation"
        if self.compacted and p.until == "settled" and self.step > 0 and (
                self.rms_step() < p.settle_speed * self.settle_reference()):
            return "settled"
        if self.step >= p.max_steps:
            if self.snapshot is not None and self.n_converged < self.n_total:
                self.note_failure()
                self.restore_densest()
            return "max_steps"
        return None

    # ----------------------------------------------------------------- densest packing
    def compact_further(self) -> bool:
        """The system converged during a ``max`` compaction: keep it as the densest
        converged state and aim at a solid fraction ``increment`` higher. False if the box
        cannot take that (the minimum-image rule; the run then ends here). Collective."""
        s = self.state
        self.snapshot = State(**{k: v.copy() for k, v in s.arrays().items()})
        self.densest_fraction = self.solid_fraction()
        self.densest_step = self.first_step + self.step
        self.densest_box = self.box.tolist()
        log.info("stage %s: converged at solid fraction %.4f (step %d)", self.stage.name,
                 self.densest_fraction, self.densest_step)
        return self.aim(self.densest_fraction * (1.0 + self.increment))

    def aim(self, target: float) -> bool:
        """Start compacting toward ``target``; False if the box cannot take it."""
        self.target = target
        try:
            self.check_compaction_target()
        except ConfigError:
            return False
        self.compacted = False
        return True

    def back_off(self) -> bool:
        """A ``max`` compaction's relaxation stopped converging: note what failed, go back
        to the densest converged state and retry with half the increment. False when there
        is no converged state or no refinement left (the run ends). Collective."""
        self.note_failure()
        if self.snapshot is None:
            return False
        self.restore_densest()
        if self.refinements_left == 0:
            return False
        self.refinements_left -= 1
        self.increment *= 0.5
        return self.aim(self.densest_fraction * (1.0 + self.increment))

    def note_failure(self):
        """Keep the diagnosis of a ``max`` compaction's relaxation that did not converge,
        with its target and step (collective)."""
        self.failure = {"target_solid_fraction": self.target,
                        "step": self.first_step + self.step, **self.diagnose()[1]}
        log.info("stage %s: no convergence at solid fraction %.4f: %s", self.stage.name,
                 self.solid_fraction(), self.failure["text"])

    def restore_densest(self):
        """Put back the densest converged state (positions, radii, box) and rebuild the
        lists and the forces from it (collective)."""
        self.state.assign({k: v.copy() for k, v in self.snapshot.arrays().items()})
        self.box[:] = self.densest_box
        self.volume = float(np.prod(self.box))
        self.local = None  # a fresh partition and list for the restored positions
        self.rebuild()
        self.compute_forces()

    def diagnose(self) -> tuple[str, dict]:
        """:func:`diagnosis` of this stage's present state (collective)."""
        counts = unconverged_counts(self.comm, self.state, self.sigma_max_t,
                                    self.require_contact_t, self.stage.params.contact_tolerance,
                                    len(self.cfg.types))
        densest = None if self.densest_fraction is None else (self.densest_fraction,
                                                              self.densest_step)
        return diagnosis(self.cfg.type_names, counts, self.history, densest,
                         since=self.relaxation_start)

    def run(self, first_step: int, resumed: bool = False) -> tuple[int, str]:
        """Integrate until the stage's termination rule; return (steps taken, reason).

        ``resumed``: the state, list and counters were restored (:meth:`restore`) at the
        point where ``on_step`` saw them; go on from there."""
        s, p = self.state, self.stage.params
        self.first_step = first_step
        if not resumed:
            self.rebuild()
            if self.rebalance_needed():  # the first list's work, not the sphere count
                self.rebuild()
            self.compute_forces()
        changes_radii = p.radius_rate > 0 or (self.compaction is not None
                                              and self.compaction.mode == "radii")
        while True:
            if self.step % p.history_every == 0:
                self.record(first_step + self.step)
                self.report_progress()
            reason = self.terminated()
            if reason is not None:
                break
            self.apply_aids()
            n = s.r.size
            if self.shift.size != n:
                self.shift = np.empty(n)
            _, self.local_kinetic = _kernels.kick_drift(
                s.x, s.v, s.f, s.inv_mass, self.moving, self.dt, self.damping, self.cap,
                self.box, self.periodic, self.nlist.x_build[:n], self.shift)
            self.keep_inside_walls()
            if not self.compacted:
                self.compact()
            self.local.halo.update(self.local.x)
            if changes_radii:
                self.local.halo.update(self.local.r)
            self.step += 1
            if communication.needs_rebuild(self.comm, self.nlist, n, self.shift,
                                           s.r if changes_radii else None,
                                           self.scale_since_build):
                self.rebuild()
            self.compute_forces()
            self.on_step(self)
        if p.radius_rate > 0:
            self.give_volume_back()
        if self.history["step"][-1] == first_step + self.step:  # recorded before the return
            for values in self.history.values():
                values.pop()
        self.record(first_step + self.step)
        self.report_progress(force=True)
        log.info("stage %s ended after %d steps: %s", self.stage.name, self.step, reason)
        return self.step, reason

    # ----------------------------------------------------------------- checkpoints
    COUNTERS = ("step", "best", "best_step", "kinetic", "rebuilds", "n_converged",
                "max_overlap", "dt", "damping", "compacted", "scale_since_build", "volume",
                "target", "increment", "refinements_left", "densest_fraction", "densest_step",
                "densest_box", "failure", "relaxation_start", "aid_best", "aid_best_step",
                "aid_steps")

    def counters(self) -> dict:
        """Everything besides the state, the list and the halo that :meth:`run` needs to go
        on (the same on every rank)."""
        out = {name: getattr(self, name) for name in self.COUNTERS}
        out["history"] = self.history
        return out

    def local_arrays(self) -> dict:
        """This rank's list and halo (``nlist/*``, ``halo/*``, ``n_levels``), for a
        checkpoint."""
        out = {f"nlist/{k}": getattr(self.nlist, k) for k in NLIST_ARRAYS}
        out.update({f"halo/{k}": getattr(self.local.halo, k) for k in HALO_ARRAYS})
        out["n_levels"] = np.array([self.nlist.n_levels])
        return out

    def restore(self, counters: dict, local_arrays: dict, partition: dict) -> None:
        """Take up a run at the point :meth:`counters`, :meth:`local_arrays` and the
        partition were saved (collective)."""
        s = self.state
        for name in self.COUNTERS:
            setattr(self, name, counters[name])
        self.history = {name: list(values) for name, values in counters["history"].items()}
        self.partition = Partition(**partition)
        halo = Halo(comm=self.comm, n_owned=s.r.size,
                    **{k: local_arrays[f"halo/{k}"] for k in HALO_ARRAYS})
        nlist = neighbours.NeighbourList(
            skin=self.skin, n_levels=int(local_arrays["n_levels"][0]),
            **{k: local_arrays[f"nlist/{k}"] for k in NLIST_ARRAYS})
        self.local = LocalSpheres(halo=halo, x=halo.extend(s.x), r=halo.extend(s.r),
                                  typ=halo.extend(s.typ), nlist=nlist)
        self.attach_local()
        self.update_moving()
        self.snapshot = local_arrays.get("densest")


def unconverged_counts(comm, state: State, sigma_max_t, require_contact_t,
                       contact_tolerance: float, n_types: int) -> np.ndarray:
    """Per type (columns), over all ranks: spheres, unconverged ones, unconverged ones
    overlapping beyond σ_max, unconverged ones touching nobody (rows; collective)."""
    s = state
    unconverged = ~s.converged
    overlapping = unconverged & (s.max_sigma > np.asarray(sigma_max_t)[s.typ])
    isolated = unconverged & (s.max_sigma <= -contact_tolerance) \
        & np.asarray(require_contact_t)[s.typ]
    rows = [np.bincount(s.typ[mask], minlength=n_types)
            for mask in (np.ones_like(unconverged), unconverged, overlapping, isolated)]
    return communication.total(comm, *np.concatenate(rows)).astype(np.int64).reshape(4, n_types)


def diagnosis(type_names, counts: np.ndarray, history: dict,
              densest: tuple[float, int] | None = None,
              since: int | None = None) -> tuple[str, dict]:
    """What an unconverged end left: a short text and the same as a mapping.

    Parameters
    ----------
    type_names : sequence of str
    counts : ndarray (4, n_types)
        :func:`unconverged_counts`: spheres, unconverged, overlapping, isolated per type.
    history : mapping
        The stage's history (``step``, ``converged_fraction``).
    densest : (float, int), optional
        A ``max`` compaction's densest converged solid fraction and its step.
    since : int, optional
        The step the relaxation began at (a compaction reached its target): the best
        converged fraction is that of the history from there on (default: all of it).

    Returns
    -------
    text : str
        E.g. ``"unconverged: fines 12 of 4000 (10 overlapping, 2 isolated); best converged
        fraction 0.9970 at step 4120"``.
    details : dict
        ``types`` (per unconverged type: ``unconverged``, ``of``, ``overlapping``,
        ``isolated``, ``other`` — touching but not a required partner),
        ``best_converged_fraction``, ``best_converged_step``, ``densest_solid_fraction``,
        ``densest_step``, and ``text``.
    """
    total, unconverged, overlapping, isolated = (np.asarray(row) for row in counts)
    types, parts = {}, []
    for t, name in enumerate(type_names):
        if unconverged[t] == 0:
            continue
        other = int(unconverged[t] - overlapping[t] - isolated[t])
        types[name] = {"unconverged": int(unconverged[t]), "of": int(total[t]),
                       "overlapping": int(overlapping[t]), "isolated": int(isolated[t]),
                       "other": other}
        kinds = [f"{count} {kind}" for count, kind in
                 ((int(overlapping[t]), "overlapping"), (int(isolated[t]), "isolated"),
                  (other, "without a required partner")) if count]
        parts.append(f"{name} {int(unconverged[t])} of {int(total[t])} ({', '.join(kinds)})")
    fractions = np.asarray(history.get("converged_fraction", []), dtype=float)
    steps = np.asarray(history.get("step", []), dtype=np.int64)
    if since is not None:
        fractions, steps = fractions[steps >= since], steps[steps >= since]
    best = int(np.argmax(fractions)) if fractions.size else None
    details = {"types": types,
               "best_converged_fraction": None if best is None else float(fractions[best]),
               "best_converged_step": None if best is None else int(steps[best]),
               "densest_solid_fraction": None if densest is None else float(densest[0]),
               "densest_step": None if densest is None else int(densest[1])}
    text = "unconverged: " + ("; ".join(parts) or "none")
    if best is not None:
        text += (f"; best converged fraction {fractions[best]:.4f} at step "
                 f"{details['best_converged_step']}")
    if densest is not None:
        text += f"; densest converged solid fraction {densest[0]:.4f} at step {densest[1]}"
    details["text"] = text
    return text, details
