"""The stage contract's pieces in-process: output checks, disk room, deferred signals, and the
shared axis / periodicity checks (the CLIs through subprocesses: tests/faults/test_seams.py)."""
import os
import signal
import time

import numpy as np
import pytest

from pipeline_common import (
    ConfigError,
    ResourceError,
    check_outputs,
    check_room,
    contract,
    run_stage,
)
from pipeline_common.validate import as_periodic, axis_index


def test_an_output_may_replace_only_the_input_it_updates(tmp_path):
    ckpt = tmp_path / "ck.h5"
    check_outputs({"--checkpoint": ckpt}, {"--resume": ckpt}, updates={"--checkpoint": "--resume"})
    with pytest.raises(ConfigError, match="--checkpoint: got .*input --resume"):
        check_outputs({"--checkpoint": ckpt}, {"--resume": ckpt})
    with pytest.raises(ConfigError, match="-o: got .*input --resume"):
        check_outputs({"-o": ckpt, "--checkpoint": tmp_path / "c2.h5"}, {"--resume": ckpt},
                      updates={"--checkpoint": "--resume"})


def test_a_hard_link_of_an_input_is_the_input(tmp_path):
    (tmp_path / "p.h5").write_bytes(b"x")
    os.link(tmp_path / "p.h5", tmp_path / "q.h5")
    with pytest.raises(ConfigError, match="would destroy it"):
        check_outputs({"-o": tmp_path / "q.h5"}, {"packing": tmp_path / "p.h5"})


def test_room_is_summed_over_the_outputs_of_one_file_system(tmp_path):
    free = os.statvfs(tmp_path).f_bavail * os.statvfs(tmp_path).f_frsize
    outputs = {"-o": tmp_path / "a", "--flow": tmp_path / "b", "--log": None}
    check_room(outputs, {"-o": free * 0.4, "--flow": free * 0.4, "--log": 1e30})  # --log not given
    with pytest.raises(ResourceError, match="-o and --flow needs about"):
        check_room(outputs, {"-o": free * 0.6, "--flow": free * 0.6})


def test_a_deferred_signal_waits_for_the_loop_and_a_second_one_does_not(stage_handlers):
    with contract.deferred_interrupts():
        os.kill(os.getpid(), signal.SIGTERM)
        assert contract.interrupt_pending() == signal.SIGTERM  # recorded, nothing raised
        with pytest.raises(contract.Interrupted) as raised:
            contract.raise_if_interrupted()
    assert raised.value.exit_status == 143
    contract.install_signal_handlers()
    with pytest.raises(contract.Interrupted):
        with contract.deferred_interrupts():
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)  # the second raises at once
            pytest.fail("not reached")


def test_an_interruption_a_finalizer_discarded_is_raised_again_after_it(stage_handlers):
    """Python discards an exception raised in ``__del__`` or a weakref callback (h5py and
    numpy objects have them); the signal must still end the run."""
    class SignalledWhileFinalized:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)  # its handler raises here, in __del__
            sum(range(1000))

    with pytest.raises(contract.Interrupted) as raised:
        SignalledWhileFinalized()
        for _ in range(500):  # the signal is sent again 0.01 s later and raises here
            time.sleep(0.01)
    assert raised.value.signum == signal.SIGTERM


def test_run_stage_maps_each_failure_to_its_exit_code(capsys):
    def failing(exc):
        def body():
            raise exc
        return body

    assert run_stage("s", failing(ConfigError("k", 1, "2"))) == 2
    assert run_stage("s", failing(ResourceError("too big"))) == 3
    assert run_stage("s", failing(contract.UnusableResultError("diverged"))) == 4
    assert run_stage("s", failing(contract.Interrupted(signal.SIGINT))) == 130
    assert run_stage("s", lambda: None) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[:3] == ["s: error: k: got 1; allowed: 2", "s: error: too big", "s: error: diverged"]
    assert err[3].startswith("s: interrupted by SIGINT")


def test_one_axis_and_periodicity_check_for_every_stage():
    assert [axis_index(a) for a in ("x", "y", "z", 0, 1, np.int64(2))] == [0, 1, 2, 0, 1, 2]
    for bad in ("w", 3, -1, True, 1.0, None):
        with pytest.raises(ConfigError, match=r"lbm.axis: got .*; allowed: 0, 1, 2 or 'x', 'y', 'z'"):
            axis_index(bad, "lbm.axis")
    assert as_periodic(True).tolist() == [True] * 3
    assert as_periodic([1, 0, 1]).tolist() == [True, False, True]
    flags = as_periodic(np.array([True, False, True]))
    flags[0] = False  # a writable copy
    for bad in ([True, False], "yes", [[True] * 3], [0.5, 1, 1]):
        with pytest.raises(ConfigError, match="periodic: got .*; allowed: a bool or three bools"):
            as_periodic(bad)
