# The source paper's study (T. Zauner, J. Comput. Phys. 313 (2016) 662-673): 10^6 spheres with
# radii over two decades (1-100 um), voxelized at h = 1, 0.5 and 0.25 um, flowed through in a
# sub-volume. For a cluster:
#
#   snakemake --workflow-profile profiles/slurm --configfile config/paper.yaml
#
# (this file has `study:`, so it replaces config/config.yaml instead of merging into it).
# Sizes: ~0.96e9 um^3 of spheres, compacted into a box of ~1090 um (nominal solid fraction 0.74;
# the whole box at h = 0.25 um would be ~4360^3 voxels), so the images cover a (400 um)^3
# region (1600^3 voxels at h = 0.25 um) and the flow a (200 um)^3 sub-volume (800^3 voxels at
# h = 0.25 um). Protocol: that of config/paper_small.yaml at this scale (a loose grain
# framework, fines clogging its pores at grain surfaces, a box compaction of everything to
# a low porosity); its design and a scaled-down check: docs/workflow.md, "The paper study's
# protocol". Lengths in um.
study: paper

packing:
  box: [1270, 1270, 1270]        # periodic; the grains alone fill it to a nominal solid
                                 # fraction 0.43 (a loose framework); the compaction shrinks
                                 # it to ~1090 um, far above 2 (2 r_max + skin) = 404 um
  walls: [false, false, false]
  seed: 1
  types:
    grains:
      count: 2000                # 0.92 of the solid volume
      radius: {law: lognormal, median: 40.0, sigma: 0.35, min: 10.0, max: 100.0}
      sigma_max: 0.05
      mass: linear               # as in config/paper_small.yaml
    # The fines, 998 000 radii of r^-3 on [1, 10] um (0.08 of the solid volume, 1e6 spheres
    # in all), as two types: the same law cut at 5 um, in its number proportions
    # (P(r > 5 um) = (5^-2 - 10^-2) / (1 - 10^-2) = 0.0303), so together they are that law.
    # The coarse ones are inserted first: inserted together, the many small fines already
    # placed exclude almost every spot for the 10 um ones (a scaled-down copy left 29 of 64 870
    # unplaced after 200 rounds; docs/workflow.md).
    coarse_fines:
      count: 30242
      radius: {law: power, exponent: -3.0, min: 5.0, max: 10.0}
      sigma_max: 0.05            # the grains' value: with 0.02 a grain-fine pair must meet
                                 # the fines' narrower window, and wedged fines needed the
                                 # radius aid to converge
    fines:
      count: 967758
      radius: {law: power, exponent: -3.0, min: 1.0, max: 5.0}
      sigma_max: 0.05            # as coarse_fines
  neighbour: {skin: 2.0}         # as in config/paper_small.yaml (fewer rebuilds while the
                                 # grains move; the default 0.3 x median radius is 0.4 um)
  engine:
    history_every: 50
    radius_rate: 0.0             # no radius aid in any stage: every radius keeps its drawn
                                 # value, so both types keep their laws
  protocol:
    - name: framework            # the grains alone, loose (nominal solid fraction 0.43)
      until: converged
      max_steps: 30000
    - name: clogging             # fines into the pores (overlaps up to 0.25 resolved by the
                                 # dynamics); grains frozen; a fine stops where it first touches
                                 # a grain (attach_to), more often in throats and at contacts
      insert: {coarse_fines: {tolerance: 0.25}, fines: {tolerance: 0.25}}   # in this order
      freeze: [grains]
      attraction_range: 0.0
      attach_to: {coarse_fines: [grains], fines: [grains]}
      random_force: 0.3
      damping: 10.0
      until: max_steps           # most fines attached by then; the rest are pulled onto their
      max_steps: 2000            # nearest partner in the next stage
    - name: compaction           # everything mobile, the box shrunk to a low porosity, relaxed
                                 # into the windows (the Farr-Groot estimate of these sizes
                                 # is 0.734; overlaps within sigma_max allow a little more)
      compaction: {mode: box, target_solid_fraction: 0.74, rate: 3.0e-4}
      until: converged
      max_steps: 50000           # at 10^6 spheres (seed 1, 2 cores) it converged after 27 194
      stagnation_window: 5000    # steps, 100 min for the whole run (docs/workflow.md)

sweeps:
  seed: [1, 2, 3]                # three realisations of the same study

voxelize:
  voxel_size: [1.0, 0.5, 0.25]
  region: [0, 0, 0, 400, 400, 400]   # the analysed images: 400^3, 800^3, 1600^3 voxels
  crop: true                     # required with a box compaction (the final box is known only
                                 # after the run); the region's edges divide every h anyway

analysis: {s2_r_max: 50.0}   # µm; a shorter S2 range keeps the blockwise S2 of the 1600³ image small

subvolumes:
  flow: [0, 0, 0, 200, 200, 200]
  rev_resolution: 0.5    # cubes of 100, 200 and 400 µm at h = 0.5 µm (up to 800³ voxels)

lbm:
  axis: [x, y, z]
  tolerance: 1.0e-6

resources:
  pack: {tasks: 64, threads_per_task: 2, mem_mb: 128000, runtime: 2880}
  voxelize: {threads: 32, mem_mb: 64000, runtime: 240}
  analysis: {threads: 32, mem_mb: 32000, runtime: 720}   # 1600³ at 0.25 µm: block by block (84 GB in memory)
  lbm: {tasks: 8, threads_per_task: 4, mem_mb: 96000, runtime: 1440}
  plots: {threads: 1, mem_mb: 16000, runtime: 60}
