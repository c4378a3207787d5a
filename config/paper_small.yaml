# The paper-like study at the size of one 2-core machine (docs/workflow.md, "Paper-like study
# on one machine", has its wall time and results):
#
#   snakemake --cores 2 --configfile config/paper_small.yaml
#
# (this file has `study:`, so it replaces config/config.yaml). Radii over two decades
# (grains 10-100 um, fines 1-5 um), a paper-like protocol (a grain framework, fines inserted
# into its pores that attach to grain surfaces while the grains are frozen, then a box
# compaction of everything to a low porosity), images at h = 1, 0.5 and 0.25 um, LBM along
# x, y and z in one (40 um)^3 flow cube at every resolution. Sizes, the measurements behind
# them and the results: docs/workflow.md, "Paper-like study on one machine". Lengths in um.
study: paper_small

packing:
  box: [520, 520, 520]           # periodic; the compaction shrinks it to 435.2 um, which stays
                                 # above 2 (2 r_max + skin) = 404 um (minimum image)
  walls: [false, false, false]
  seed: 1
  types:
    grains:
      count: 800                 # 800 grains: enough solid volume that the compacted box
                                 # keeps the minimum image for r_max = 100 um
      radius: {law: power, exponent: -3.0, min: 10.0, max: 100.0}   # number median 14 um,
                                 # solid volume spread evenly over 10-100 um
      sigma_max: 0.05
      mass: linear
    fines:
      count: 99200               # 1e5 spheres in all
      radius: {law: power, exponent: -3.0, min: 1.0, max: 5.0}   # fines up to 10 um did
                                 # not fit into a converged framework (insertion refused)
      sigma_max: 0.05            # the grains' value: with 0.02 a few fines stayed wedged
                                 # between grains beyond their window (docs/workflow.md)
  neighbour: {skin: 2.0}
  engine:
    history_every: 50
  protocol:
    # No radius aid in any stage: every sphere keeps its drawn radius (with the aid on, the
    # grains lost 3.7 % of their solid volume; docs/workflow.md).
    - name: framework            # the grains alone, loose (nominal solid fraction 0.43)
      until: converged
      max_steps: 30000
    - name: clogging             # fines into the pores (overlaps up to 0.25 resolved by the
                                 # dynamics); grains frozen; a fine stops where it first touches
                                 # a grain (attach_to), more often in throats and at contacts
      insert: {fines: {tolerance: 0.25}}
      freeze: [grains]
      attraction_range: 0.0
      attach_to: {fines: [grains]}
      random_force: 0.3
      damping: 10.0
      until: max_steps           # ~60 % attached by then; the rest are pulled onto their
      max_steps: 2000            # nearest partner in the next stage
    - name: compaction           # everything mobile, the box shrunk to a low porosity, relaxed
                                 # into the windows
      compaction: {mode: box, target_solid_fraction: 0.74, rate: 3.0e-4}
      until: converged
      max_steps: 20000
      stagnation_window: 4000

voxelize:
  voxel_size: [1.0, 0.5, 0.25]
  region: [150, 150, 150, 270, 270, 270]   # the analysed (120 um)^3 cube: 120^3, 240^3 and
                                           # 480^3 voxels (the whole box at 0.25 um: 1741^3)
  crop: true                     # required with a box compaction (the final box is known only
                                 # after the run); the region's edges divide every h anyway

analysis: {s2_r_max: 40.0}

subvolumes:
  flow: [190, 190, 190, 230, 230, 230]   # a (40 um)^3 cube at the region's centre: 40^3, 80^3
                                         # and 160^3 voxels; it holds pieces of several grains
                                         # (a 48 um cube made the study run over 60 min)
  rev_edges: [20, 40, 80]        # representative volume: cubes from the flow cube's corner, the
  rev_resolution: 1.0            # largest up to the region's edge, at h = 1 um (the 40 um one
                                 # is the flow cube itself)

lbm:
  axis: [x, y, z]
  precision: float32             # ~2x the float64 update rate (docs/lbm.md)
  tolerance: 1.0e-4
  max_steps: 20000
  bounce_back: [cli, halfway]    # interpolated (the study's k), halfway beside it on the same
                                 # flow images

report:
  render_resolution: 1.0

resources:
  pack: {tasks: 1, threads_per_task: 2}
  voxelize: {threads: 2, mem_mb: 4000}
  analysis: {threads: 2, mem_mb: 6000}
  lbm: {tasks: 1, threads_per_task: 2, mem_mb: 4000}
  plots: {threads: 1}
