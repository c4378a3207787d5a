"""Running a benchmark's child on several checkouts, alternating, each run a fresh process.

Used by the benchmarks that compare this tree with others (``--baseline``): every repeat
runs the child once per tree, in turn, so that all trees see the same machine load.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

THIS_TREE = Path(__file__).resolve().parents[1]


def parser(description: str, repeats: int) -> argparse.ArgumentParser:
    """The options every side-by-side benchmark has: ``--baseline`` (checkouts of other
    code), ``--repeats`` and the hidden ``--child`` (one run, in a fresh process)."""
    options = argparse.ArgumentParser(description=description)
    options.add_argument("--baseline", nargs="*", default=[], help="checkouts of other code")
    options.add_argument("--repeats", type=int, default=repeats)
    options.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    return options


def trees_of(baselines) -> dict[str, Path]:
    """This tree (``this``) and the ``baselines`` checkouts, by folder name."""
    return {"this": THIS_TREE, **{Path(b).name: Path(b).resolve() for b in baselines}}


def alternating_runs(script, trees: dict[str, Path], child_args, repeats: int) -> dict:
    """Per tree, the JSON printed last by ``script --child *child_args`` (run with that
    tree's code first on the path, in the tree), ``repeats`` times, the trees in turn."""
    runs = {name: [] for name in trees}
    for _ in range(repeats):
        for name, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), str(tree / "benchmarks")]))
            done = subprocess.run([sys.executable, str(script), "--child", *map(str, child_args)],
                                  cwd=tree, env=env, check=True, capture_output=True, text=True)
            runs[name].append(json.loads(done.stdout.strip().splitlines()[-1]))
    return runs
