"""A rectangular room seen by a 180° scanner: exact ranges by ray casting (test data only)."""

import numpy as np

ANGLE_MIN = -np.pi / 2
ANGLE_INC = np.radians(0.5)
BEAMS = 361


def ranges_in_box(pose, half_x=4.0, half_y=3.0, noise=0.0, rng=None):
    """Ranges (m) from sensor pose (x, y, phi) to the walls of a box centred at the origin."""
    x, y, phi = pose
    a = phi + ANGLE_MIN + ANGLE_INC * np.arange(BEAMS)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (half_x - x) / c, np.where(c < 0, (-half_x - x) / c, np.inf))
        ty = np.where(s > 0, (half_y - y) / s, np.where(s < 0, (-half_y - y) / s, np.inf))
    r = np.minimum(tx, ty)
    if noise > 0.0:
        r = r + (rng or np.random.default_rng(0)).normal(0.0, noise, r.shape)
    return r.astype(np.float64)


def trajectory(n, speed=0.02):
    """A slow straight drive along x with a gentle turn: n poses (x, y, phi)."""
    t = np.arange(n)
    return np.stack([-1.5 + speed * t, 0.3 * np.sin(t / 40.0), 0.002 * t], axis=1)
