"""Fixtures shared by the packing tests."""
import numba
import pytest


@pytest.fixture(scope="module")
def one_numba_thread():
    """Small systems run on one numba thread: a parallel launch per kernel costs more than
    the work, and bit-identity of resumed runs holds for a fixed thread count."""
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(threads)
