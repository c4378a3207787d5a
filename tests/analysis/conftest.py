"""Shared image makers for the analysis tests."""
import numpy as np
import pytest


def ball_image(radius, margin=3, offset=(0.3, 0.1, -0.2)):
    """A pore ball (True inside) of ``radius`` voxels, off-centre, in a box with a margin."""
    n = int(2 * radius + 2 * margin)
    centre = (n - 1) / 2 + np.asarray(offset)
    x = np.arange(n)
    dist_sq = ((x[:, None, None] - centre[0]) ** 2 + (x[None, :, None] - centre[1]) ** 2
               + (x[None, None, :] - centre[2]) ** 2)
    return dist_sq < radius**2


def boolean_model(n, radius, porosity, rng):
    """A periodic Boolean model: Poisson-many balls of ``radius`` (voxels) in an n³ box.

    Returns the pore mask (outside every ball) and the intensity (balls per voxel³),
    chosen so that the expected porosity exp(-intensity · 4/3 π r³) is ``porosity``.
    """
    intensity = -np.log(porosity) / (4 / 3 * np.pi * radius**3)
    count = rng.poisson(intensity * n**3)
    return _paint(rng.random((count, 3)) * n, n, radius), intensity


def scaled_boolean_model(box_radii, radius, porosity, rng):
    """A Boolean model of unit balls in a periodic box ``box_radii`` radii wide, drawn
    once and voxelized with ``radius`` voxels per ball radius (the same model at any
    resolution for the same ``rng`` seed)."""
    intensity = -np.log(porosity) / (4 / 3 * np.pi)
    centres = rng.random((rng.poisson(intensity * box_radii**3), 3)) * box_radii * radius
    return _paint(centres, int(round(box_radii * radius)), radius)


def _paint(centres, n, radius):
    """Pore mask of an n³ periodic box outside the balls of ``radius`` at ``centres``."""
    solid = np.zeros((n, n, n), bool)
    reach = int(np.ceil(radius))
    offsets = np.arange(-reach - 1, reach + 2)
    for c in centres:
        base = np.floor(c).astype(int)
        idx = [(base[a] + offsets) % n for a in range(3)]
        d = [(base[a] + offsets - c[a]) for a in range(3)]
        dist_sq = d[0][:, None, None] ** 2 + d[1][None, :, None] ** 2 + d[2][None, None, :] ** 2
        solid[np.ix_(*idx)] |= dist_sq < radius**2
    return ~solid


@pytest.fixture(scope="session")
def boolean_image():
    """One periodic Boolean-model image (96³, r = 6 voxels, porosity 0.5), shared."""
    return boolean_model(96, 6.0, 0.5, np.random.default_rng(2016))


@pytest.fixture
def small_random(rng):
    """A small random pore mask with some structure (9 x 10 x 11)."""
    from scipy import ndimage
    field = ndimage.uniform_filter(rng.random((9, 10, 11)), 2, mode="wrap")
    return field > np.median(field)


@pytest.fixture(params=["maximum", "descending"])
def painter(request, monkeypatch):
    """Each of the two painters of the local thickness's balls, whatever their radii."""
    from analysis import poresize
    monkeypatch.setattr(poresize, "painter_for", lambda radius_sq, n_voxels: request.param)
    return request.param
