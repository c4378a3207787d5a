"""Distance transform and local thickness vs brute force; analytic pore sizes."""
import numpy as np
import pytest

from analysis import distance_transform, local_thickness, pore_size_distribution, poresize

from . import naive
from .conftest import ball_image, boolean_model

PERIODIC_CASES = [(True, True, True), (False, False, False), (True, False, True)]


def small_images(rng):
    """Non-cubic images: smoothed noise, plain noise, a cut of a Boolean model."""
    from scipy import ndimage
    smooth = ndimage.uniform_filter(rng.random((10, 9, 11)), 3, mode="wrap") > 0.47
    noise = rng.random((13, 6, 8)) < 0.8
    boolean = boolean_model(16, 2.5, 0.45, rng)[0][:, :11, :7]
    return [smooth, noise, boolean]


@pytest.mark.parametrize("periodic", [(True, True, True), (False, False, False),
                                      (False, True, True)])
def test_distance_transform_matches_brute_force(small_random, periodic):
    got = distance_transform(small_random, periodic)
    np.testing.assert_allclose(got, naive.distance_to_solid(small_random, periodic), atol=1e-5)


@pytest.mark.parametrize("periodic", PERIODIC_CASES)
def test_distance_transform_is_exact_in_float32(rng, periodic):
    """The float32 square roots of the exact squared distances (the brute force's
    float64 distances rounded to float32 are the same numbers)."""
    for pore in small_images(rng):
        expected = naive.distance_to_solid(pore, periodic).astype(np.float32)
        assert np.array_equal(distance_transform(pore, periodic), expected)


def test_distance_transform_is_the_edt_packages_output(rng):
    import edt
    shapes = [(40, 33, 27), (1, 30, 20), (25, 1, 1), (6, 50, 3)]
    for shape, share in zip(shapes, [0.9, 0.6, 0.7, 0.97]):
        pore = rng.random(shape) < share
        pore.flat[rng.integers(pore.size)] = False
        assert np.array_equal(distance_transform(pore), edt.edt(pore, black_border=False))


@pytest.mark.parametrize("periodic", PERIODIC_CASES)
@pytest.mark.parametrize("integer_radii", [False, True])
def test_local_thickness_is_the_brute_force_bit_for_bit(rng, periodic, integer_radii, painter):
    for pore in small_images(rng):
        got = local_thickness(pore, 0.25, periodic, integer_radii=integer_radii)
        expected = 0.25 * naive.local_thickness(pore, periodic, integer_radii)
        assert np.array_equal(got, expected.astype(np.float32))


@pytest.mark.parametrize("integer_radii", [False, True])
def test_local_thickness_of_a_boolean_model_is_the_union_of_dilations(integer_radii, painter):
    """A 44 x 48 x 36 cut of a Boolean model (radii up to ~9 voxels), against each
    radius's centres dilated by its ball (scipy), distances from scipy's transform."""
    from scipy import ndimage
    pore = boolean_model(48, 5.0, 0.45, np.random.default_rng(7))[0][:44, :, 6:42]
    dist = ndimage.distance_transform_edt(pore)
    assert np.array_equal(distance_transform(pore), dist.astype(np.float32))
    radius_sq = np.rint(dist**2).astype(int)
    if integer_radii:
        radius_sq = np.floor(np.sqrt(radius_sq) + 1e-6).astype(int) ** 2
    expected = naive.local_thickness_by_dilation(radius_sq).astype(np.float32)
    assert np.array_equal(local_thickness(pore, integer_radii=integer_radii), expected)


def test_spherical_pore_has_its_radius():
    """Inside a pore ball of radius r almost every voxel lies in an inscribed ball of
    radius within one voxel of r (the rim voxels of the digital ball are covered only by
    smaller lattice-centred balls; their share shrinks as r grows)."""
    r = 10
    got = pore_size_distribution(ball_image(r), voxel_size=1.0, bins=20)
    thickness = got.local_thickness[ball_image(r)]
    assert thickness.max() <= r + 1e-6
    assert np.mean(thickness >= r - 1) > 0.95
    assert got.mean_radius == pytest.approx(r - 0.5, abs=0.5)
    assert got.volume_fraction.sum() == pytest.approx(1.0)
    assert got.cumulative[0] == pytest.approx(1.0) and got.cumulative[-1] == 0.0


def test_periodic_slab_thickness_is_half_the_width():
    pore = np.zeros((8, 8, 24), bool)
    pore[:, :, 4:14] = True            # 10 voxels wide: centres at distance <= 5.5 ... 1
    got = pore_size_distribution(pore, voxel_size=2.0, periodic=True)
    np.testing.assert_allclose(got.local_thickness[pore], 2.0 * 5.0)
    assert got.max_radius == pytest.approx(10.0)
    assert got.quantile(0.5) == pytest.approx(10.0)


def test_bad_inputs():
    with pytest.raises(ValueError, match="no solid"):
        pore_size_distribution(np.ones((4, 4, 4), bool))
    with pytest.raises(ValueError, match="bins"):
        pore_size_distribution(ball_image(3), bins=0)
    with pytest.raises(ValueError, match="painter: got 'fast', expected one of auto, maximum, "
                                         "descending"):
        local_thickness(ball_image(3), painter="fast")


def test_ridge_containment_thresholds_are_exact():
    """``need[s, r2]`` is the smallest squared radius r2' > r2 whose discrete ball, at a
    neighbour offset of squared length s, holds the discrete ball of r2: checked by listing
    the balls' offsets (a smaller threshold keeps balls that could be dropped, a larger one
    drops balls that set a maximum)."""
    from analysis._kernels_thickness import _containment_thresholds
    top = 150
    need = _containment_thresholds(top)
    grid = np.stack(np.meshgrid(*[np.arange(-13, 14)] * 3, indexing="ij"), -1).reshape(-1, 3)
    norm = (grid**2).sum(1)
    for s, offset in ((1, (1, 0, 0)), (2, (1, 1, 0)), (3, (1, 1, 1))):
        shifted = ((grid - offset) ** 2).sum(1)
        for r2 in range(1, top + 1):
            farthest = shifted[norm <= r2 - 1].max()
            expected = max(r2 + 1, farthest + 1)
            assert need[s, r2] == (expected if expected <= top else top + 1), (s, r2)


def test_painter_for_picks_pointers_for_large_balls_only():
    """The maximum painting writes about r³ voxels per ball, the descending one looks up
    about r² rows: small ridge balls get the first, balls of tens of voxels the second."""
    n_voxels = 256 ** 3
    assert poresize.painter_for(np.full(10 ** 6, 8 ** 2), n_voxels) == "maximum"
    assert poresize.painter_for(np.full(10 ** 6, 60 ** 2), n_voxels) == "descending"
    # a few large balls among many small ones do not pay for the pointers
    few_large = np.concatenate([np.full(10 ** 6, 4), np.full(10, 60 ** 2)])
    assert poresize.painter_for(few_large, n_voxels) == "maximum"


def test_distance_ridge_alone_paints_the_local_thickness(rng):
    """The ridge's balls are inscribed balls (radius² the squared distance at the centre),
    fewer than the pore voxels, and dilated alone (scipy) they give the local thickness."""
    for pore in small_images(rng):
        centres, radius_sq = poresize.distance_ridge(pore)
        dist = naive.distance_to_solid(pore, np.zeros(3, bool))
        assert np.array_equal(radius_sq, np.rint(dist[tuple(centres.T)] ** 2))
        assert 0 < radius_sq.size < np.count_nonzero(pore)
        at_ridge = np.zeros(pore.shape, int)
        at_ridge[tuple(centres.T)] = radius_sq
        assert np.array_equal(local_thickness(pore),
                              naive.local_thickness_by_dilation(at_ridge).astype(np.float32))
