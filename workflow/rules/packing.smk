"""Packing: the resolved packing section of each sweep variant, then the MPI packer."""


rule packing_config:
    """The packing section of one variant, resolved (defaults filled, sweep values applied)."""
    output:
        "results/{study}/{variant}/config/packing.yaml",
    params:
        section=lambda wildcards: json.dumps({"packing": VARIANTS[wildcards.variant]}),
        script=script("write_section.py"),
    conda:
        "../envs/pipeline.yaml"
    log:
        "logs/{study}/{variant}/packing_config.log",
    localrule: True
    shell:
        "python {params.script} {params.section:q} -o {output} > {log} 2>&1"


rule pack:
    """Pack the spheres: `tasks` MPI ranks (python -m mpi4py: one failing rank aborts all),
    each with threads_per_task numba threads, so ranks x threads = the cores booked.
    Checkpoints (packing.checkpoint_every) and resumes a killed run, like the LBM."""
    input:
        config="results/{study}/{variant}/config/packing.yaml",
    output:
        "results/{study}/{variant}/packing.h5",
    conda:
        "../envs/pipeline.yaml"
    log:
        "logs/{study}/{variant}/pack.log",
    threads: mpi_cores("pack")
    resources:
        tasks=RESOURCES["pack"]["tasks"],
        cpus_per_task=RESOURCES["pack"]["threads_per_task"],
        mpi="mpiexec",
        mem_mb=RESOURCES["pack"]["mem_mb"],
        runtime=RESOURCES["pack"]["runtime"],
    params:
        numba_threads=lambda wildcards, threads, resources: numba_threads_per_rank(
            "pack", threads, resources.tasks),
        resumable=resumable(),
        ckpt=checkpoint_file("{study}/{variant}/pack"),
    shell:
        "NUMBA_NUM_THREADS={params.numba_threads} {params.resumable} {params.ckpt} -- "
        "{resources.mpi} -n {resources.tasks} python -m mpi4py -m packing {input.config} "
        "-o {output} > {log} 2>&1"
