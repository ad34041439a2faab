import math

import numpy as np
import pytest

import fsgslam


def test_sensor_model_follows_the_paper():
    m = fsgslam.SensorModel()
    # eq. (1) at 3 m: -5.43 mm; eq. (3) at 3 m: 5.87 mm
    assert m.bias_m(3.0) == pytest.approx(-0.00543, abs=1e-5)
    assert m.sigma_r_m(3.0) == pytest.approx(0.00587, abs=1e-5)
    assert m.sigma_phi_rad == pytest.approx(math.radians(0.0083))
    assert m.beam_count == 361


def test_convert_gives_points_covariances_and_mask():
    m = fsgslam.SensorModel()
    r = np.array([1.0, np.nan, 8.191, 2.0])
    pts, cov, valid = m.convert(r, -0.1, 0.1)
    assert pts.shape == (4, 2) and cov.shape == (4, 2, 2) and valid.dtype == bool
    assert valid.tolist() == [True, False, False, True]
    assert np.allclose(cov, np.transpose(cov, (0, 2, 1)))


def test_bad_parameters_raise():
    with pytest.raises(ValueError):
        fsgslam.SensorModel(range_mode="9m")
    with pytest.raises(fsgslam.ConfigError):
        fsgslam.SensorModel(sigma_r_scale=0.0)
    with pytest.raises(ValueError):
        fsgslam.SensorModel().convert(np.ones(3), 0.0, 0.0)
