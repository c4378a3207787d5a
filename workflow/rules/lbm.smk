"""Permeability by Lattice-Boltzmann, per image and flow axis."""


rule permeability:
    """Darcy permeability along one axis (k in lattice units, m² and darcy), tortuosity;
    `tasks` MPI ranks (slabs along the flow axis) of threads_per_task numba threads each.
    Checkpoints every lbm.checkpoint_every steps; a rerun of a killed job resumes (a checkpoint
    of other settings is refused and the run starts afresh, saying so)."""
    input:
        image=flow_image,
        config="results/{study}/config/lbm.yaml",
        # interpolated bounce-back (lbm.bounce_back cli / bouzidi) needs the exact spheres
        **({"packing": "results/{study}/{variant}/packing.h5"} if LBM_NEEDS_PACKING else {}),
    output:
        "results/{study}/{variant}/h{resolution}/permeability_{axis}.json",
    conda:
        "../envs/pipeline.yaml"
    log:
        "logs/{study}/{variant}/h{resolution}/permeability_{axis}.log",
    threads: mpi_cores("lbm")
    resources:
        tasks=RESOURCES["lbm"]["tasks"],
        cpus_per_task=RESOURCES["lbm"]["threads_per_task"],
        mpi="mpiexec",
        mem_mb=RESOURCES["lbm"]["mem_mb"],
        runtime=RESOURCES["lbm"]["runtime"],
    params:
        numba_threads=lambda wildcards, threads, resources: numba_threads_per_rank(
            "lbm", threads, resources.tasks),
        resumable=resumable(),
        ckpt=checkpoint_file("{study}/{variant}/h{resolution}/permeability_{axis}"),
        packing=lambda wildcards, input: f"--packing {input.packing}" if LBM_NEEDS_PACKING else "",
    shell:
        "NUMBA_NUM_THREADS={params.numba_threads} {params.resumable} {params.ckpt} -- "
        "{resources.mpi} -n {resources.tasks} python -m mpi4py -m lbm {input.image} "
        "--axis {wildcards.axis} --config {input.config} {params.packing} -o {output} > {log} 2>&1"
