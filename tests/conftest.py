"""Test-wide settings: small numba thread count, headless rendering, shared fixtures."""
import dataclasses
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline_common import contract

os.environ.setdefault("NUMBA_NUM_THREADS", "2")
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data"


@pytest.fixture
def rng():
    """A seeded generator, so every random test case is reproducible."""
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def berea_pore():
    """The 200^3 Berea sandstone image (True = pore), 5.345 um voxels; skipped if absent."""
    path = DATA / "berea_200.npz"
    if not path.exists():
        pytest.skip(f"{path} not found")
    return np.load(path)["im"].astype(bool)


@pytest.fixture
def stage_handlers():
    """The stage contract's SIGINT/SIGTERM handlers installed for one test, then removed."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    contract.install_signal_handlers()
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)
    sys.unraisablehook = sys.__unraisablehook__


def assert_same_tree(a, b, where=""):
    """Two results equal field by field (dataclasses, tuples and lists recursively), arrays
    bit for bit with their dtype, NaN equal to NaN."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same_tree(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_tree(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype, where
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b or (a != a and b != b), where      # NaN equals NaN here
