"""darlei/faults.py tells the machine's faults from a body's, on real errors: an allocation
Python cannot make, descriptors run out under a real limit, MuJoCo refusing a malformed model.
(MuJoCo's own allocation failures under a real address-space limit, and a worker killed by
libgomp, are in tests/test_evolution_executor.py; whole commands under `ulimit` in
tests/test_fault_matrix.py.)"""

from __future__ import annotations

import errno
import pickle
import resource

import pytest

from darlei import config as cfg
from darlei import faults
from darlei.errors import ModelError, ResourceError, SimulationError
from tests import fault_jobs


def caught(fn, *args) -> BaseException:
    try:
        fn(*args)
    except BaseException as e:  # noqa: BLE001 - the error itself is under test
        return e
    raise AssertionError(f"{fn} raised nothing")


def test_the_machines_faults_by_type_errno_and_words() -> None:
    memory = caught(bytearray, 2**62)
    assert isinstance(memory, MemoryError) and faults.machine_errno(memory) == errno.ENOMEM
    fds = caught(fault_jobs.out_of_descriptors)
    assert faults.machine_errno(fds) == errno.EMFILE
    wrapped = RuntimeError("training failed")
    wrapped.__cause__ = fds
    assert faults.machine_errno(wrapped) == errno.EMFILE  # found down the chain
    assert faults.machine_errno(RuntimeError("can't start new thread")) == errno.EAGAIN
    assert faults.words_errno("libgomp: Thread creation failed: Resource temporarily "
                              "unavailable") == errno.EAGAIN
    assert faults.words_errno("terminate called after throwing an instance of "
                              "'std::bad_alloc'") == errno.ENOMEM


def test_a_bodys_faults_are_not_the_machines() -> None:
    from darlei.tasks.body import load_task_body

    bad = caught(load_task_body, "<mujoco><worldbody><bogus/></worldbody></mujoco>",
                 cfg.preset("smoke").task)
    assert isinstance(bad, ModelError) and faults.machine_errno(bad) == 0
    assert faults.machine_errno(SimulationError("unstable in 60% of the steps")) == 0
    assert faults.machine_errno(BlockingIOError(errno.EAGAIN, "busy")) == 0  # not the machine
    assert faults.machine_errno(ValueError("x")) == 0


def test_a_resource_error_says_what_ran_out_and_the_limit_in_force() -> None:
    error = faults.resource_error(caught(bytearray, 2**62), "sampling")
    assert isinstance(error, ResourceError) and isinstance(error, OSError)
    assert error.errno == errno.ENOMEM and str(error).startswith("out of memory (MemoryError")
    assert pickle.loads(pickle.dumps(error)).errno == errno.ENOMEM  # crosses processes
    with fault_jobs.limit(resource.RLIMIT_NOFILE, 900):
        assert "`ulimit -n`, now 900" in faults.advice(errno.EMFILE)
    with pytest.raises(ResourceError, match="too many open files"):
        faults.reraise_machine(caught(fault_jobs.out_of_descriptors))
    faults.reraise_machine(ValueError("not the machine"))  # returns


def test_a_resource_error_of_a_thread_that_cannot_start_is_the_machines() -> None:
    """The engine's ResourceError(EAGAIN) after three workers died of libgomp's 'Thread
    creation failed' is a machine fault at the CLI too (it was taken for a bug)."""
    import errno

    from darlei.errors import ResourceError
    from darlei.faults import machine_errno

    e = ResourceError(errno.EAGAIN, "no thread could start (worker cpu:0 died (exit code 1): "
                      "libgomp: Thread creation failed) (training g0005 on cpu:0, 3 times)")
    assert machine_errno(e) == errno.EAGAIN
    from darlei.cli import machine_error

    text, code = machine_error(e, ["evolve", "--run-dir", "runs/x"])
    assert code == 75 and text.startswith("no thread could start")
