# Pore clogging: a framework of large grains is packed, then frozen; fines are inserted into
# its pore space and wander (random search forces) until they attach to a surface (the
# window attraction pulls a fine onto its nearest partner within the attraction range).
# Shows: `insert`, `freeze`, per-stage σ_max and random forces; fines concentrated at grain
# surfaces, compared with an uncorrelated placement by packing.structure.
#
# Size knob: multiply both counts by s and every box edge by s^(1/3) (same densities).
# Here 60 grains and 1500 fines, ~20 s on one shared core (the fast test uses 500 fines).
# Lengths in µm.
packing:
  box: [60, 60, 60]              # periodic on every axis
  seed: 3
  types:
    grains:
      count: 60
      radius: {law: lognormal, median: 8.0, sigma: 0.1, min: 6.5, max: 10.0}
      sigma_max: 0.05
    fines:
      count: 1500
      radius: {law: power, exponent: -3.0, min: 0.6, max: 1.0}
      sigma_max: 0.02            # <= the grains' value: a grain-fine pair must satisfy both
      require_contact: true
  neighbour: {skin: 0.4}
  protocol:
    - name: framework            # the grains alone (the fines are inserted later)
      until: converged
      max_steps: 20000
      radius_rate: 1.0e-4        # a grain wedged for radius_patience steps may shrink,
      radius_bound: 0.03         # at most 3 %
    - name: clogging
      insert: {fines: {tolerance: 0.0}}   # into the pores, overlapping nothing
      freeze: [grains]           # the framework stays exactly where it is
      random_force: 0.5          # fines search at half the displacement cap per step
      attraction_range: 0.0      # no pull toward a nearby fine: fines stop where they first touch
      attach_to: {fines: [grains]}   # ... a grain: a fine resting only on fines keeps searching
      until: converged           # every fine attached to a grain or to an attached fine
      max_steps: 30000
      stagnation_window: 5000
