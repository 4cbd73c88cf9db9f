"""The measurement-model interface carries a nonlinear (EKF) range-bearing sensor unchanged."""

from dataclasses import dataclass

import numpy as np

from tracker import BirthComponent, GLMBConfig, GLMBFilter
from tracker.models import MeasurementModel


@dataclass(frozen=True)
class RangeBearing(MeasurementModel):
    """Range (m) and bearing (rad, atan2(y, x)) from the origin; EKF linearisation."""

    sigma_r: float = 5.0
    sigma_b: float = 0.01
    ndim_meas: int = 2

    def predict_measurement(self, means):
        x, y = means[:, 0], means[:, 2]
        rng = np.hypot(x, y)
        z_hat = np.stack([rng, np.arctan2(y, x)], axis=1)
        h = np.zeros((means.shape[0], 2, 4))
        h[:, 0, 0] = x / rng
        h[:, 0, 2] = y / rng
        h[:, 1, 0] = -y / rng**2
        h[:, 1, 2] = x / rng**2
        return z_hat, h

    def noise_covariance(self):
        return np.diag([self.sigma_r**2, self.sigma_b**2])

    def residual(self, z, z_hat):
        d = z - z_hat
        d[..., 1] = (d[..., 1] + np.pi) % (2 * np.pi) - np.pi
        return d


def test_ekf_range_bearing_track_along_the_bearing_cut():
    model = RangeBearing()
    cfg = GLMBConfig(p_detect=0.95, clutter_rate=0.5, births=(BirthComponent(-800.0, 0.0, vx=5.0, vy=0.0, sigma_pos_m=30.0),))
    # Clutter "bounds" in measurement space: range 0-2000 m, bearing -pi..pi.
    f = GLMBFilter(cfg, bounds=(0.0, -np.pi, 2000.0, np.pi), rng=np.random.default_rng(0), measurement=model)
    rng = np.random.default_rng(1)
    state = np.array([-800.0, 5.0, 0.0, 0.0])  # along the +-pi bearing cut: noise flips the sign
    errors = []
    for k in range(15):
        z_true = model.predict_measurement(state[None])[0][0]
        z = z_true + rng.normal(0, [5.0, 0.01])
        z[1] = (z[1] + np.pi) % (2 * np.pi) - np.pi
        est = f.step(float(k), z[None])
        if k >= 2:
            assert [e.label for e in est] == [(0, 0)], (k, est)
            # Every detection is used, the one across the cut included (needs the wrapped residual).
            assert est[0].existence > 0.97, (k, est[0].existence)
            errors.append(np.hypot(*(est[0].position - state[[0, 2]])))
        state = np.array([state[0] + state[1], state[1], state[2] + state[3], state[3]])
    assert np.max(errors) < 30.0
