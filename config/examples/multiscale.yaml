# A paper-like two-decade rock model (radii 0.5–50 µm): a framework of large grains is
# packed, fines are inserted into its pore space and attach to grain surfaces while the
# framework is frozen, and a final stage relaxes everything together (grains may now move,
# fines in throats and at contacts are squeezed into their windows).
# Shows: a three-stage protocol over two decades of radii (8 grid levels), insertion into a
# framework, freezing and release, per-stage σ_max.
#
# Size knob: multiply both counts by s and every box edge by s^(1/3). Here 60 grains and
# 4000 fines (about a minute on one shared core; the fast test runs it with 600 fines); the
# paper's scale is s ≈ 250 (10⁶ spheres).
# Lengths in µm.
packing:
  box: [232, 232, 232]           # periodic; > 2 × (2 r_max + skin) on every axis
  seed: 11
  types:
    grains:
      count: 60
      radius: {law: lognormal, median: 30.0, sigma: 0.2, min: 20.0, max: 50.0}
      sigma_max: 0.05
    fines:
      count: 4000
      radius: {law: power, exponent: -3.0, min: 0.5, max: 2.5}
      sigma_max: 0.02            # <= the grains' value: a grain-fine pair must satisfy both
  neighbour: {skin: 1.0}         # µm; larger than 0.3 × the median (fine) radius, so fines
                                 # search the large pores in fewer steps
  protocol:
    - name: framework            # the grains alone
      until: converged
      max_steps: 20000
      radius_rate: 1.0e-4        # bounded shrink of a grain wedged for radius_patience steps
      radius_bound: 0.03
    - name: fines                # fines into the pores; they stop where they first touch
      insert: {fines: {tolerance: 0.0}}
      freeze: [grains]
      attraction_range: 0.0
      attach_to: {fines: [grains]}   # a fine resting only on fines keeps searching
      random_force: 0.3          # fines search at 0.3 × the displacement cap per step
      damping: 10.0              # 1/time, ~10 × auto: a fine that touches stops within ~2 steps
      radius_rate: 1.0e-3        # a fine wedged at a grain contact for 200 steps shrinks,
      radius_patience: 200       # at most 5 %
      radius_bound: 0.05
      until: max_steps           # ~99 % attached by then (half-life ~700 steps); the rest
      max_steps: 5000            # attach in the next stage
    - name: relax                # everything mobile again, into the windows; stragglers are
      until: converged           # pulled onto their nearest partner (default attraction)
      max_steps: 5000
      radius_rate: 1.0e-3
      radius_patience: 200
      radius_bound: 0.05
