"""Permeability by Lattice-Boltzmann, per image and flow axis; one job per variant (the
rendered resolution, the first axis) also writes the velocity field (flow_AXIS.h5 with its
.xdmf sidecar for ParaView). Every further scheme of `lbm.bounce_back` runs on the same flow
images (bounce_back_SCHEME/permeability_AXIS.json)."""

PERMEABILITY_PARAMS = dict(
    numba_threads=lambda wildcards, threads, resources: numba_threads_per_rank(
        "lbm", threads, resources.tasks),
    resumable=resumable(),
    ckpt=checkpoint_file("{study}/{variant}/h{resolution}/permeability_{axis}"),
    packing=lambda wildcards, input: f"--packing {input.packing}" if LBM_NEEDS_PACKING else "",
)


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
        permeability="results/{study}/{variant}/h{resolution}/permeability_{axis}.json",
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
        **PERMEABILITY_PARAMS,
        flow="",
        bounce_back="",
    shell:
        "NUMBA_NUM_THREADS={params.numba_threads} {params.resumable} {params.ckpt} -- "
        "{resources.mpi} -n {resources.tasks} python -m mpi4py -m lbm {input.image} "
        "--axis {wildcards.axis} --config {input.config} {params.packing} {params.flow} "
        "{params.bounce_back} "
        "-o {output.permeability} > {log} 2>&1"


use rule permeability as permeability_with_flow with:
    output:
        permeability="results/{study}/{variant}/h{resolution}/permeability_{axis}.json",
        flow="results/{study}/{variant}/h{resolution}/flow_{axis}.h5",
        xdmf="results/{study}/{variant}/h{resolution}/flow_{axis}.xdmf",
    params:
        **PERMEABILITY_PARAMS,
        flow=lambda wildcards, output: f"--flow {output.flow}",
        bounce_back="",
    wildcard_constraints:
        resolution=re.escape(FLOW_FIELD_RESOLUTION),
        axis=re.escape(FLOW_FIELD_AXIS),


ruleorder: permeability_with_flow > permeability


use rule permeability as permeability_bounce_back with:
    output:
        permeability="results/{study}/{variant}/h{resolution}/bounce_back_{scheme}/permeability_{axis}.json",
    log:
        "logs/{study}/{variant}/h{resolution}/bounce_back_{scheme}/permeability_{axis}.log",
    params:
        ckpt=checkpoint_file("{study}/{variant}/h{resolution}/bounce_back_{scheme}/permeability_{axis}"),
        bounce_back="--bounce-back {scheme}",
        packing=lambda wildcards, input: (f"--packing {input.packing}"
                                          if LBM_NEEDS_PACKING and wildcards.scheme != "halfway" else ""),
