"""workflow/scripts/stale_locks.py: only the locks of an owner that provably ended are removed."""
import importlib.util
import io
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import psutil
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "workflow" / "scripts" / "stale_locks.py"
spec = importlib.util.spec_from_file_location("stale_locks", SCRIPT)
stale_locks = importlib.util.module_from_spec(spec)
spec.loader.exec_module(stale_locks)


def _locks(folder, n=0):
    folder.mkdir(parents=True, exist_ok=True)
    files = [folder / f"{n}.input.lock", folder / f"{n}.output.lock"]
    for f in files:
        f.write_text("results/x.h5\n")
    return files


def _owner(folder, pid, lock_files, host=None, started=None):
    host = host or socket.gethostname()
    record = folder / f"owner-{host}-{pid}.json"
    record.write_text(json.dumps({"host": host, "pid": pid, "started": started,
                                  "lock_files": [f.name for f in lock_files]}))
    return record


@pytest.fixture
def ended_pid():
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(proc.stdout)


def test_record_of_this_process_is_running_and_kept(tmp_path):
    files = _locks(tmp_path)
    record = stale_locks.record_owner(tmp_path, files)
    owner = json.loads(record.read_text())
    assert owner["pid"] == os.getpid() and owner["lock_files"] == ["0.input.lock", "0.output.lock"]
    assert owner["started"] == pytest.approx(psutil.Process().create_time())
    assert stale_locks.stale_locks(tmp_path) == []
    assert stale_locks.remove_stale_locks(tmp_path) == []
    assert all(f.exists() for f in files)
    assert "running" in stale_locks.report(tmp_path)[0]


def test_no_locks_no_record(tmp_path):
    assert stale_locks.record_owner(tmp_path, []) is None
    assert stale_locks.report(tmp_path / "none") == [f"{tmp_path / 'none'}: no locks"]


def test_locks_of_an_ended_owner_are_removed_with_a_message(tmp_path, ended_pid):
    stale = _locks(tmp_path, 0)
    record = _owner(tmp_path, ended_pid, stale, started=1.0)
    live = _locks(tmp_path, 1)
    stale_locks.record_owner(tmp_path, live)
    assert "ended" in stale_locks.report(tmp_path)[0]
    message = io.StringIO()
    assert stale_locks.remove_stale_locks(tmp_path, stream=message) == stale
    assert not record.exists() and not any(f.exists() for f in stale)
    assert all(f.exists() for f in live)
    assert (f"Removed stale Snakemake lock(s) 0.input.lock, 0.output.lock of Snakemake process "
            f"{ended_pid} on {socket.gethostname()}, which no longer runs") in message.getvalue()


def test_a_reused_pid_is_not_the_recorded_owner(tmp_path):
    files = _locks(tmp_path)
    _owner(tmp_path, os.getpid(), files, started=psutil.Process().create_time() - 3600)
    assert [entry[2] for entry in stale_locks.stale_locks(tmp_path)] == [files]


def test_locks_of_another_host_or_without_record_are_left_alone(tmp_path, ended_pid):
    foreign = _locks(tmp_path, 0)
    _owner(tmp_path, ended_pid, foreign, host="another-node", started=1.0)
    unrecorded = _locks(tmp_path, 1)
    (tmp_path / "owner-garbled.json").write_text("{not json")
    assert stale_locks.remove_stale_locks(tmp_path) == []
    assert all(f.exists() for f in foreign + unrecorded)
    lines = stale_locks.report(tmp_path)
    assert lines[0] == f"0.input.lock: Snakemake pid {ended_pid} on another-node: unknown"
    assert lines[2].startswith("1.input.lock: no owner record") and "snakemake --unlock" in lines[2]


def test_cli_lists_and_removes(tmp_path, ended_pid):
    files = _locks(tmp_path)
    _owner(tmp_path, ended_pid, files, started=1.0)
    listed = subprocess.run([sys.executable, SCRIPT, "--lock-dir", tmp_path], capture_output=True,
                            text=True, check=True)
    assert f"0.input.lock: Snakemake pid {ended_pid} on {socket.gethostname()}: ended" in listed.stdout
    assert all(f.exists() for f in files)
    removed = subprocess.run([sys.executable, SCRIPT, "--lock-dir", tmp_path, "--remove"],
                             capture_output=True, text=True, check=True)
    assert "Removed stale Snakemake lock(s)" in removed.stdout and "no locks" in removed.stdout
    assert not any(f.exists() for f in files)
