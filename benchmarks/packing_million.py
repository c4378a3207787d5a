"""Benchmark 5: N = 10^6 spheres, radii 1–100 µm, to convergence within a wall-time budget.

The system of ``packing_multiscale.py`` (2 % grains r^-3 on [20, 100] µm, fines r^-3 on
[1, 5] µm, random start at nominal solid fraction ``--phi``, radius changes ≤ 5 %) with the
skin ``--skin`` at a displacement cap of 0.1 µm per step. The run must end by
``--minutes`` after the start of the script, on a machine that may be shared, so it first
times ``--calibrate`` steps, then runs to convergence with a step limit that fits the
remaining time at that (early, most expensive) rate × ``--step-allowance``; if the wall
clock still runs out, the progress recorder stops the run and what it had recorded is
reported (``"termination": "wall_time"``). Every progress line also goes to
``--progress-log`` (JSON lines), so even a killed run leaves its converged fraction over
time (``--plot IMAGE`` draws it). Prints JSON: steps, wall time, s per sphere-step, peak RSS,
max overlap, solid fraction (nominal, and of the union of the spheres, overlaps counted
once, after the timing), rattlers, converged fraction over time. ``--phi 0.8 --sigma-max
0.1 0.1`` is the low-porosity case; ``--compact-to PHI`` makes it a protocol of two stages
(the random start at ``--phi`` until converged, then a box compaction at ``--compact-rate``
per step to the nominal solid fraction PHI, relaxed until converged), with the steps of
each stage; ``--output`` also writes the packing. Usage::

    NUMBA_NUM_THREADS=2 nohup python benchmarks/packing_million.py --minutes 38 \\
        > benchmarks/out/packing_million.json 2> benchmarks/out/packing_million.err &
"""
import argparse
import json
import re
import resource
import time
from pathlib import Path

import packing
from packing_multiscale import config
from voxelize.continuum import continuum_solid_fraction

CAP = 0.1  # µm per step
FIELD = re.compile(r"(\w+)=([-+0-9.eE]+|inf|nan)")


class WallTimeUp(Exception):
    """Raised from the progress stream once the wall-time budget is spent."""


class ProgressRecorder:
    """A text stream for ``packing.run``: keeps (wall s, step, fields) of every progress
    line, appends them to a JSON-lines log, and stops the run after ``deadline``."""

    def __init__(self, log_path: Path, deadline: float, t0: float):
        self.log_path, self.deadline, self.t0 = log_path, deadline, t0
        self.records = []
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log_path.write_text("")

    def write(self, text):
        if not text.startswith("packing["):
            return len(text)
        step = int(text.split(": ", 1)[1].split("/")[0].split(",")[0])
        record = {"wall_s": time.perf_counter() - self.t0, "step": step,
                  **{k: float(v) for k, v in FIELD.findall(text)}}
        self.records.append(record)
        with self.log_path.open("a") as log:
            log.write(json.dumps(record) + "\n")
        if time.perf_counter() > self.deadline:
            raise WallTimeUp(text)
        return len(text)

    def flush(self):
        pass


def plot_progress(log_path: Path, image: Path):
    """Converged fraction against wall time from a progress log (a figure for the docs)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    records = [json.loads(line) for line in log_path.read_text().splitlines() if line]
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    ax.plot([r["wall_s"] / 60 for r in records], [r["converged"] for r in records], "-")
    ax.set_xlabel("wall time since start (min), shared 2-core machine")
    ax.set_ylabel("converged fraction")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.set_title("10⁶ spheres, radii 1–100 µm", fontsize=10)
    fig.tight_layout()
    fig.savefig(image)


def million_config(n, phi, skin, max_steps, until="converged", sigma_max=(0.05, 0.02),
                   attraction_range=None, window_push=None, radius_rate=None, compact_to=None,
                   compact_rate=1e-4, seed=1):
    """The system at ``n`` spheres (``attraction_range``, ``window_push`` None: the
    engine's; ``radius_rate`` None: the benchmark's 1e-4); ``compact_to``: a second stage
    compacts the box to that nominal solid fraction."""
    engine = {key: value for key, value in (("attraction_range", attraction_range),
                                            ("window_push", window_push),
                                            ("radius_rate", radius_rate)) if value is not None}
    cfg = config(n, phi, max_steps, seed=seed, skin=skin, sigma_max=sigma_max,
                 max_displacement=CAP / skin, until=until, **engine)
    if compact_to is not None:
        cfg["protocol"] = [{"name": "random_start"}, {"name": "compaction", "compaction": {
            "mode": "box", "target_solid_fraction": compact_to, "rate": compact_rate}}]
    return cfg


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000000)
    ap.add_argument("--phi", type=float, default=0.55)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--skin", type=float, default=1.0, help="µm")
    ap.add_argument("--sigma-max", type=float, nargs=2, default=(0.05, 0.02),
                    metavar=("GRAINS", "FINES"), help="largest overlap allowed per type")
    ap.add_argument("--attraction-range", type=float,
                    help="µm (default: the engine's, the skin)")
    ap.add_argument("--window-push", type=float,
                    help="fraction of the window a violated pair is pushed into (default: "
                         "the engine's)")
    ap.add_argument("--radius-rate", type=float,
                    help="the radius aid's largest change per step (default 1e-4; 0: off)")
    ap.add_argument("--compact-to", type=float,
                    help="then compact the box to this nominal solid fraction (a second stage)")
    ap.add_argument("--compact-rate", type=float, default=1e-4,
                    help="relative box-edge change per step of --compact-to")
    ap.add_argument("--minutes", type=float, default=30.0, help="wall-time budget")
    ap.add_argument("--calibrate", type=int, default=60, help="steps timed first")
    ap.add_argument("--step-allowance", type=float, default=3.0,
                    help="step limit = remaining time / early cost per step × this")
    ap.add_argument("--log-interval", type=float, default=20.0)
    ap.add_argument("--progress-log", type=Path,
                    default=Path("benchmarks/out/packing_million_progress.jsonl"))
    ap.add_argument("--plot", type=Path, help="only plot --progress-log to this image")
    ap.add_argument("--output", type=Path,
                    help="also write the packing here (packing.h5) if it converged, after "
                         "the timing")
    args = ap.parse_args()
    if args.plot:
        plot_progress(args.progress_log, args.plot)
        return
    t0 = time.perf_counter()
    deadline = t0 + 60.0 * args.minutes
    model = {"sigma_max": tuple(args.sigma_max), "attraction_range": args.attraction_range,
             "window_push": args.window_push, "radius_rate": args.radius_rate,
             "seed": args.seed}
    packing.run(million_config(12000, args.phi, args.skin, 2, "max_steps", **model))  # compile
    t_cal = time.perf_counter()
    packing.run(million_config(args.n, args.phi, args.skin, args.calibrate, "max_steps",
                               **model))
    calibration = (time.perf_counter() - t_cal) / args.calibrate  # s per step, setup included
    max_steps = int((deadline - time.perf_counter()) / calibration * args.step_allowance)
    recorder = ProgressRecorder(args.progress_log, deadline, t0)
    t_run = time.perf_counter()
    out = {"benchmark": "packing_million", "n": args.n, "phi_initial": args.phi,
           "skin_um": args.skin, **model, "compact_to": args.compact_to,
           "compact_rate": args.compact_rate, "cap_um": CAP,
           "calibration_s_per_step": calibration,
           "max_steps": max_steps}
    try:
        p = packing.run(million_config(args.n, args.phi, args.skin, max_steps,
                                       compact_to=args.compact_to,
                                       compact_rate=args.compact_rate, **model),
                        progress_stream=recorder, log_interval=args.log_interval)
    except WallTimeUp:
        last = recorder.records[-1]
        out.update({"termination": "wall_time", "converged": False, "steps": last["step"],
                    "converged_fraction": last.get("converged"),
                    "max_overlap": last.get("max_overlap")})
    else:
        info, stage = p.config["run"], p.config["run"]["stages"][-1]
        hist = p.history[stage["name"]]
        stride = max(1, len(hist["step"]) // 40)
        out.update({
            "termination": stage["termination"], "converged": p.converged, "steps": p.steps,
            "converged_fraction": stage["converged_fraction"],
            "max_overlap": info["max_overlap"], "solid_fraction": info["solid_fraction"],
            "rattlers": info["rattlers"], "size_report": info["size_report"],
            "stages": [{key: s.get(key) for key in ("name", "steps", "termination",
                                                     "solid_fraction", "rebuilds",
                                                     "grid_levels", "radius_aid_steps")}
                       for s in info["stages"]],
            "converged_fraction_history": [[int(s), float(c)] for s, c in zip(
                hist["step"][::stride], hist["converged_fraction"][::stride])]})
    wall = time.perf_counter() - t_run
    if out["termination"] != "wall_time":  # overlaps counted once, outside the timing
        union = continuum_solid_fraction(p.center, p.radius, p.box, periodic=True)
        out.update({"union_solid_fraction": union.value, "union_error": union.error})
        if args.output is not None:  # a packing for the next stages only if it converged
            out["output"] = str(args.output) if p.converged else "not written: not converged"
            if p.converged:
                packing.write(p, args.output)
    out.update({"run_seconds": wall, "s_per_sphere_step": wall / (args.n * max(out["steps"], 1)),
                "script_seconds": time.perf_counter() - t0,
                "peak_rss_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20,
                "progress": [[round(r["wall_s"], 1), r["step"], r.get("converged")]
                             for r in recorder.records]})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
