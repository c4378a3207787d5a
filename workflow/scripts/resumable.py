"""Run a stage command that checkpoints, resuming from the checkpoint a killed run left.

``python resumable.py CHECKPOINT -- COMMAND ...`` runs ``COMMAND --checkpoint CHECKPOINT``,
adding ``--resume CHECKPOINT`` when that file exists (a killed or failed earlier attempt of
the same job left it). When the resumed run refuses the checkpoint (its error message names
the checkpoint: written for another image, config or settings, already past a lowered step
cap, or incomplete), the checkpoint is removed and the command runs once more from the
start, saying so; any other failure is returned as it is and the checkpoint kept for the
next attempt. After success the checkpoint and its emptied folders are removed.

The stage CLIs (``python -m lbm``, ``python -m packing``) take ``--checkpoint`` and
``--resume``; the workflow's rules call them through this script (docs/faults.md). The
checkpoint is not a Snakemake output: Snakemake deletes the outputs of a failed job, and the
checkpoint must survive exactly that.
"""
from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from pathlib import Path

TAIL_BYTES = 64 * 1024  # how much of the command's output is searched for the refusal


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", type=Path, help="where the command keeps its checkpoint")
    p.add_argument("--keep-root", type=Path, default=None,
                   help="remove emptied folders of the checkpoint up to (not including) this one")
    p.usage = "%(prog)s CHECKPOINT [--keep-root FOLDER] -- COMMAND ..."
    return p


def _run(command: list[str]) -> tuple[int, str]:
    """Run ``command``, copying its output to stderr as it comes; return the exit status and
    the tail of the output. SIGTERM / SIGINT to this script are passed on to the command."""
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    forwarded = {sig: signal.signal(sig, lambda s, _f: proc.send_signal(s))
                 for sig in (signal.SIGTERM, signal.SIGINT)}
    tail = b""
    try:
        while chunk := proc.stdout.read1(65536):
            sys.stderr.buffer.write(chunk)
            sys.stderr.buffer.flush()
            tail = (tail + chunk)[-TAIL_BYTES:]
        status = proc.wait()
    finally:
        for sig, handler in forwarded.items():
            signal.signal(sig, handler)
    return status, tail.decode(errors="replace")


def refusal(output: str, checkpoint: Path) -> str | None:
    """The error line of ``output`` that names ``checkpoint``, or None.

    The stage CLIs print ``error: <message>``; a refused checkpoint's message starts with
    (InputFileError) or contains (ConfigError) the path given to ``--resume``.
    """
    names = {str(checkpoint), str(checkpoint.resolve())}
    for line in output.splitlines():
        if "error" in line.lower() and any(name in line for name in names):
            return line.strip()
    return None


def _remove_checkpoint(checkpoint: Path, keep_root: Path | None) -> None:
    checkpoint.unlink(missing_ok=True)
    if keep_root is None:
        return
    root = keep_root.resolve()
    folder = checkpoint.resolve().parent
    while folder != root and root in folder.parents:
        try:
            folder.rmdir()
        except OSError:  # not empty (another job's checkpoint) or already gone
            break
        folder = folder.parent


def main(argv=None) -> int:
    """Run the command with checkpoint and resume; return its exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--" not in argv or argv.index("--") == len(argv) - 1:
        _parser().error("give the stage command after --")
    split = argv.index("--")
    args, command = _parser().parse_args(argv[:split]), argv[split + 1:]
    checkpoint = args.checkpoint
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    fresh = [*command, "--checkpoint", str(checkpoint)]
    if checkpoint.exists():
        print(f"resumable: resuming from {checkpoint} (left by an earlier attempt)", file=sys.stderr)
        status, output = _run([*fresh, "--resume", str(checkpoint)])
        refused = refusal(output, checkpoint) if status != 0 else None
        if refused is not None:
            print(f"resumable: the checkpoint was refused ({refused}); removing it and starting "
                  "from the beginning", file=sys.stderr)
            checkpoint.unlink()
            status, _ = _run(fresh)
    else:
        status, _ = _run(fresh)
    if status == 0:
        _remove_checkpoint(checkpoint, args.keep_root)
    elif checkpoint.exists():
        print(f"resumable: exit status {status}; {checkpoint} kept, the next attempt resumes "
              "from it", file=sys.stderr)
    return status if status >= 0 else 128 - status


if __name__ == "__main__":
    sys.exit(main())
