import numpy as np
import pytest

import fsgslam
from room import ANGLE_INC, ANGLE_MIN, BEAMS, ranges_in_box


def on_walls(ends, pose=(0.0, 0.0, 0.0), hx=4.0, hy=3.0, tol=0.05):
    """Fraction of endpoints (sensor frame) on the box walls."""
    x, y, phi = pose
    c, s = np.cos(phi), np.sin(phi)
    pts = ends.reshape(-1, 2)
    wx = x + c * pts[:, 0] - s * pts[:, 1]
    wy = y + s * pts[:, 0] + c * pts[:, 1]
    return np.mean((np.abs(np.abs(wx) - hx) < tol) | (np.abs(np.abs(wy) - hy) < tol))


def test_extract_segments_finds_the_walls():
    pose = (0.5, -0.5, 0.3)
    r = ranges_in_box(pose, noise=0.003)
    ends, covs = fsgslam.extract_segments(r, ANGLE_MIN, ANGLE_INC)
    assert ends.shape[1] == 4 and covs.shape == (len(ends), 2, 2)
    assert 3 <= len(ends) <= 6  # four walls, corners may split a wall in view
    assert on_walls(ends, pose) == 1.0
    assert np.all(covs[:, 0, 0] > 0) and np.allclose(covs, covs.transpose(0, 2, 1))


def test_extract_segments_with_the_grid():
    pose = (0.0, 0.0, 0.0)
    g = fsgslam.FuzzyGrid()
    r = ranges_in_box(pose)
    # a fresh grid supports nothing: no segment
    g.update(r, ANGLE_MIN, ANGLE_INC, pose)
    ends, _ = fsgslam.extract_segments(r, ANGLE_MIN, ANGLE_INC, grid=g, pose=pose)
    assert len(ends) == 0
    for _ in range(40):
        g.update(r, ANGLE_MIN, ANGLE_INC, pose)
    ends, _ = fsgslam.extract_segments(r, ANGLE_MIN, ANGLE_INC, grid=g, pose=pose)
    assert len(ends) >= 3 and on_walls(ends) == 1.0
    with pytest.raises(ValueError):
        fsgslam.extract_segments(r, ANGLE_MIN, ANGLE_INC, grid=g)
    with pytest.raises(ValueError):
        fsgslam.extract_segments(r[None, :], ANGLE_MIN, ANGLE_INC)


def test_grid_sets_and_support():
    g = fsgslam.FuzzyGrid(fsgslam.GridConfig(cell_size_m=0.1))
    assert g.origin is None and g.updates == 0
    assert g.sets()["support"].max() == 0.0
    pose = (0.0, 0.0, 0.0)
    r = ranges_in_box(pose)
    for _ in range(40):
        g.update(r.astype(np.float32), ANGLE_MIN, ANGLE_INC, pose)
    s = g.sets()
    n = g.cells_per_side
    assert set(s) == {"empty", "occupied", "ambiguous", "indeterminate", "support"}
    assert all(a.shape == (n, n) and a.dtype == np.float64 for a in s.values())
    assert g.cell_size == pytest.approx(0.1) and g.updates == 40
    ox, oy = g.origin
    # the wall in front (x = 4) is supported, free space in the middle is empty
    col = int((3.95 - ox) / g.cell_size)
    row = int((0.0 - oy) / g.cell_size)
    assert s["support"][row, col] > 0.5 and s["occupied"][row, col] > 0.8
    col_free = int((2.0 - ox) / g.cell_size)
    assert s["empty"][row, col_free] > 0.9 and s["support"][row, col_free] < 0.1
    assert g.support_at(3.99, 0.0) == pytest.approx(s["support"][row, col], abs=0.2)
    # fuzzy set identities: A = min(E, O), I = min(1-E, 1-O)
    assert np.allclose(s["ambiguous"], np.minimum(s["empty"], s["occupied"]))
    assert np.allclose(s["indeterminate"], np.minimum(1 - s["empty"], 1 - s["occupied"]))
    assert g.config.cell_size_m == pytest.approx(0.1)
    g.clear()
    assert g.sets()["occupied"].max() == 0.0
    with pytest.raises(ValueError):
        g.update(r, ANGLE_MIN, ANGLE_INC, (0.0, 0.0))
    with pytest.raises(fsgslam.InputError):
        g.update(r, ANGLE_MIN, ANGLE_INC, (np.nan, 0.0, 0.0))


def test_pipeline_grid_snapshot():
    pl = fsgslam.Pipeline()
    r = ranges_in_box((0.0, 0.0, 0.0))
    for k in range(5):
        pl.step(r, ANGLE_MIN, ANGLE_INC, 0.1 * k)
    g = pl.grid()
    assert g.updates == 5
    assert g.sets()["occupied"].max() > 0.1


def test_match_scans_recovers_the_displacement():
    a = (0.0, 0.0, 0.0)
    b = (0.12, -0.05, 0.04)
    rng = np.random.default_rng(3)
    ra = ranges_in_box(a, noise=0.003, rng=rng)
    rb = ranges_in_box(b, noise=0.003, rng=rng)
    m = fsgslam.match_scans(ra, rb, ANGLE_MIN, ANGLE_INC)
    assert m.converged and m.pairs > 200
    assert np.allclose(m.displacement, b, atol=[0.01, 0.01, 0.003])
    # the error is within a few standard deviations of the reported covariance
    e = m.displacement - np.array(b)
    assert e @ np.linalg.solve(m.covariance, e) < 30.0
    assert m.covariance.shape == (3, 3) and m.raw_covariance.shape == (3, 3)
    assert m.iterations >= 1 and m.current_points > 300 and m.residual_rms_m < 0.02
    assert m.information_ratio > 0 and not m.degenerate and m.mean_chi2 > 0
    m2 = fsgslam.match_scans(ra, rb, ANGLE_MIN, ANGLE_INC, initial_guess=b)
    assert np.allclose(m2.displacement, m.displacement, atol=2e-3)
    with pytest.raises(fsgslam.InputError):
        fsgslam.match_scans(np.full(BEAMS, np.nan), rb, ANGLE_MIN, ANGLE_INC)
    with pytest.raises(fsgslam.InputError):
        fsgslam.match_scans(ra, rb, ANGLE_MIN, ANGLE_INC, initial_guess=(np.inf, 0, 0))
    with pytest.raises(ValueError):
        fsgslam.match_scans(ra, rb.astype(np.int32), ANGLE_MIN, ANGLE_INC)
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.match_scans(ra, rb, ANGLE_MIN, ANGLE_INC, config=_bad_wlsm())


def _bad_wlsm():
    c = fsgslam.WlsmConfig()
    c.max_iterations = 0
    return c
