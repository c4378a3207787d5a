"""Stale locks: a Snakemake killed mid-study leaves .snakemake/locks behind. Each run records
its lock files with its host, pid and start time (onstart); the next run removes the locks of
a recorded owner that provably no longer runs, before Snakemake checks them
(workflow/scripts/stale_locks.py; docs/faults.md). Live, foreign-host or unrecorded locks stay."""
import importlib.util
from pathlib import Path


def _load_script_module(name):
    spec = importlib.util.spec_from_file_location(
        name, Path(workflow.basedir) / "workflow" / "scripts" / f"{name}.py")
    loaded = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(loaded)
    return loaded


stale_locks = _load_script_module("stale_locks")
stale_locks.remove_stale_locks(stale_locks.DEFAULT_LOCK_DIR)


onstart:
    stale_locks.record_owner(Path(workflow.persistence.path) / "locks",
                             getattr(workflow.persistence, "_lockfile", {}).values())
