# Compaction: a loose random packing is compacted toward a target solid fraction and relaxed.
# Stage "grow" multiplies every radius by (1 + rate) per step until the nominal solid
# fraction Σ V_i / V_box reaches the target, then relaxes until every sphere meets its window;
# stage "squeeze" then shrinks the box along z (uniaxial, affine) to a higher target.
# Shows: both compaction modes and that the output box is the final box.
#
# Size knob: multiply the counts by s and every box edge by s^(1/3). Here 600 spheres, a few
# seconds on one core. Lengths in µm.
packing:
  box: [30, 30, 30]              # periodic on every axis
  seed: 5
  types:
    large: {count: 150, radius: {law: uniform, min: 2.0, max: 2.4}, sigma_max: 0.05}
    small: {count: 450, radius: {law: uniform, min: 1.0, max: 1.2}, sigma_max: 0.05}
  engine:
    max_steps: 20000
  protocol:
    - name: grow                 # from solid fraction ~0.25 (random placement)
      compaction: {mode: radii, target_solid_fraction: 0.55, rate: 5.0e-4}
      until: converged
    - name: squeeze              # the lid comes down: the box shrinks along z only
      compaction: {mode: box, target_solid_fraction: 0.62, rate: 2.0e-4, axes: [z]}
      until: converged
