# 10^7 spheres over two decades of radii (1-100 um) on 64 MPI ranks: the paper study's
# packing scaled tenfold at the same densities (box edge x 10^(1/3)). For a SLURM cluster:
#
#   pip install -e '.[cluster]'
#   snakemake --workflow-profile profiles/slurm --configfile config/packing_1e7.yaml \
#       --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION \
#       results/packing_1e7/base/packing.h5
#
# The pack job is one sbatch job of 64 tasks (ranks) x 2 CPUs (numba threads), launched as
# `srun -n 64 python -m mpi4py -m packing ...`; it checkpoints every packing.checkpoint_every
# steps and a resubmitted job resumes (same rank count for a mid-stage checkpoint).
# Projection from the measured halo and communication share: docs/packing_mpi.md.
# Without the target the whole study runs (images of a (400 um)^3 region, LBM in (200 um)^3).
# Lengths in um.
study: packing_1e7

packing:
  box: [2478, 2478, 2478]
  walls: [false, false, false]
  seed: 1
  types:
    grains:
      count: 20000
      radius: {law: lognormal, median: 40.0, sigma: 0.35, min: 10.0, max: 100.0}
      sigma_max: 0.05
    fines:
      count: 9980000
      radius: {law: power, exponent: -3.0, min: 1.0, max: 10.0}
      sigma_max: 0.02
  neighbour: {skin: 3.0}
  checkpoint_every: 2000
  engine:
    max_steps: 200000
    stagnation_window: 20000
    radius_rate: 1.0e-4
    radius_bound: 0.05
  protocol:
    - {name: pack, until: converged}

voxelize:
  voxel_size: [1.0]
  region: [0, 0, 0, 400, 400, 400]

analysis: {}

subvolumes:
  flow: [0, 0, 0, 200, 200, 200]

lbm:
  axis: [x]
  tolerance: 1.0e-5

resources:
  # rank 0 gathers every sphere for insertion, output and checkpoints (~2 GB at 10^7)
  pack: {tasks: 64, threads_per_task: 2, mem_mb: 256000, runtime: 4320}
  voxelize: {threads: 32, mem_mb: 64000, runtime: 240}
  analysis: {threads: 32, mem_mb: 192000, runtime: 720}
  lbm: {tasks: 8, threads_per_task: 4, mem_mb: 96000, runtime: 1440}
  plots: {threads: 1, mem_mb: 16000, runtime: 60}
