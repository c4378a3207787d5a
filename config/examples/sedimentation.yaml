# Sedimentation: grains rain down onto a floor under gravity, settle into a bed, and the bed
# is relaxed without gravity so that every grain meets the paper's window criterion.
# Shows: walls on z, a gravity vector, per-stage damping, `until: settled`, and a
# solid-fraction profile along z that is dense at the floor and empty at the lid.
#
# Size knob: `types.grains.count` (300 here, ~2 s on one core). To scale by s at the same
# bed height, multiply the count by s and the x and y edges by sqrt(s) (s = 8: 2400 grains,
# same stages, settled and converged). A taller bed (every edge × s^(1/3)) also needs the
# step limits of `fall` and `settle` times about s^(1/3): the grains fall further.
# Lengths in µm; time in the engine's unit (docs/packing.md, Protocol: with `mass: area` a
# grain resting on the floor under gravity g is pressed into it by σ ≈ g/(4k)).
packing:
  box: [40, 40, 80]
  walls: [z]                    # floor at z = 0, lid at z = 80; x and y periodic
  seed: 1
  types:
    grains:
      count: 300
      radius: {law: lognormal, median: 3.0, sigma: 0.12, min: 2.4, max: 3.8}
      sigma_max: 0.05
  engine:
    random_force: 0.0           # gravity does the searching here
  protocol:
    - name: fall                # light damping: the grains reach the floor quickly
      gravity: [0, 0, -0.01]    # σ ≈ 0.0025 per grain of load above a contact
      damping: 0.1
      window_push: 0.0          # a continuous window force: a loaded contact has an equilibrium
      until: max_steps
      max_steps: 4000
    - name: settle              # full damping (auto), until the bed is at rest
      gravity: [0, 0, -0.01]
      window_push: 0.0
      until: settled
      settle_speed: 0.05        # RMS step below 5 % of the damped free-fall step (a
      max_steps: 20000          # frictionless bed creeps slowly; ~11000 steps here)
    - name: relax               # gravity off: overlaps from the weight relax into the window
      until: converged
      max_steps: 10000
