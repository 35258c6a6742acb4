"""Constant-velocity Kalman filter for the target, fed with noisy position measurements (pure numpy).

Model (per world axis x, y, z independently; all three axes are filtered at once as arrays of 2-state
filters, i.e. a block-diagonal 6-state filter):

* state ``[p, v]`` (m, m/s), transition ``F = [[1, dt], [0, 1]]``;
* continuous white-noise acceleration (CWNA) of power spectral density ``q = accel_std^2``
  [m^2/s^3] (``accel_std`` in m/s^(3/2), i.e. (m/s^2)/sqrt(Hz)), discretized exactly:
  ``Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``;
* measurement ``z = p + N(0, meas_std^2)`` (m), ``H = [1, 0]``,
  ``R = max(meas_std, meas_floor)^2``.

Each :meth:`TargetEstimator.update` is one predict (by ``dt``) followed by one measurement update with the
Joseph-form covariance update.  Exposed covariances are (6, 6) in the order
``[px, py, pz, vx, vy, vz]``.

Perfect measurements (``meas_std = 0``): the gain is computed with ``R = meas_floor^2`` (default
``meas_floor = 1e-9`` m), which keeps ``S >= R > 0`` so the update stays well conditioned even when the
covariance collapses (e.g. ``accel_std = 0`` too, where an exact ``R = 0`` update would divide rounding
noise by rounding noise), and the reported position is then set to the measurement itself, so it equals
the truth bit for bit.  The velocity is then the ``R -> 0`` limit up to a relative ``R / P_pp`` (negligible):
with ``accel_std = 0`` it is the least-squares slope through the measurements (exact for a constant-velocity
target from the second update on); with ``accel_std > 0`` the velocity error on a constant-velocity target
shrinks geometrically (factor ~ -0.27 per step at steady state).
``meas_floor`` is used only when ``meas_std < meas_floor``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gym_uav_formation.validation import finite_float, nonnegative, vec3

__all__ = ["TargetEstimator", "cv_process_noise", "cv_transition"]




def cv_transition(dt: float) -> np.ndarray:
    """Per-axis constant-velocity transition ``F = [[1, dt], [0, 1]]`` (2, 2) for ``dt`` [s]."""
    return np.array([[1.0, dt], [0.0, 1.0]])


def cv_process_noise(dt: float, accel_std: float) -> np.ndarray:
    """Per-axis CWNA process noise ``accel_std^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]]`` (2, 2).

    ``accel_std`` [m/s^(3/2)] is the square root of the white-acceleration spectral density.
    """
    return accel_std**2 * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])


class TargetEstimator:
    """Constant-velocity Kalman filter of the target position and velocity (world frame, SI).

    Args:
        dt: time between updates [s], > 0.
        meas_std: position measurement noise std per axis [m], >= 0 (0: perfect measurements, see module doc).
        accel_std: sqrt of the white-acceleration power spectral density [m/s^(3/2)], >= 0.
        init_pos_std: initial position std per axis [m], >= 0 (set it to ``meas_std`` for the
            statistically exact initialization from one measurement; the default 1 m is conservative).
        init_vel_std: initial velocity std per axis [m/s], >= 0 (the initial velocity estimate is 0).
        meas_floor: floor on the measurement std used in the gain [m], > 0 (see module doc).

    Usage: :meth:`reset` once per episode with the true position and the episode's generator, then
    :meth:`update` every ``dt`` with the true target position.  Randomness: each measurement consumes
    exactly 3 standard normals from the generator given at reset, whatever ``meas_std`` (also 0), so the
    random stream does not depend on the noise level; the same seed gives identical estimates.
    """

    def __init__(
        self,
        dt: float,
        meas_std: float = 0.0,
        accel_std: float = 1.0,
        init_pos_std: float = 1.0,
        init_vel_std: float = 1.0,
        meas_floor: float = 1e-9,
    ) -> None:
        self.dt = finite_float("dt", dt)
        if self.dt <= 0.0:
            raise ValueError(f"dt must be > 0, got {self.dt}")
        self.meas_std = nonnegative("meas_std", meas_std)
        self.accel_std = nonnegative("accel_std", accel_std)
        self.init_pos_std = nonnegative("init_pos_std", init_pos_std)
        self.init_vel_std = nonnegative("init_vel_std", init_vel_std)
        self.meas_floor = finite_float("meas_floor", meas_floor)
        if self.meas_floor <= 0.0:
            raise ValueError(f"meas_floor must be > 0, got {self.meas_floor}")
        self._F = cv_transition(self.dt)
        self._Q = cv_process_noise(self.dt, self.accel_std)
        self._R = max(self.meas_std, self.meas_floor) ** 2
        self._rng: np.random.Generator | None = None
        self._x = np.zeros((3, 2))  # per axis [p, v]
        self._P = np.zeros((3, 2, 2))  # per axis covariance (posterior)
        self._P_prior = np.zeros((3, 2, 2))
        self._innov = np.zeros(3)
        self._S = np.zeros(3)
        self._ready = False

    # --- properties -------------------------------------------------------------------------------------
    @property
    def transition(self) -> np.ndarray:
        """Per-axis transition matrix ``F`` (2, 2)."""
        return self._F.copy()

    @property
    def process_noise(self) -> np.ndarray:
        """Per-axis process noise ``Q`` (2, 2) [m^2, m^2/s, m^2/s^2]."""
        return self._Q.copy()

    @property
    def position(self) -> np.ndarray:
        """Estimated target position (3,) [m]."""
        self._check_ready()
        return self._x[:, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        """Estimated target velocity (3,) [m/s]."""
        self._check_ready()
        return self._x[:, 1].copy()

    @property
    def covariance(self) -> np.ndarray:
        """Posterior covariance (6, 6), order ``[px, py, pz, vx, vy, vz]``."""
        self._check_ready()
        return self._to6(self._P)

    @property
    def prior_covariance(self) -> np.ndarray:
        """Predicted (prior) covariance of the last update (6, 6), same order; zeros before the first update."""
        self._check_ready()
        return self._to6(self._P_prior)

    @property
    def innovation(self) -> np.ndarray:
        """Last innovation ``z - p_pred`` (3,) [m]; zeros before the first update."""
        self._check_ready()
        return self._innov.copy()

    @property
    def innovation_covariance(self) -> np.ndarray:
        """Last innovation covariance ``S`` (3, 3), diagonal [m^2]."""
        self._check_ready()
        return np.diag(self._S)

    @property
    def nis(self) -> float:
        """Normalized innovation squared of the last update, ``nu^T S^-1 nu`` (chi-square with 3 dof)."""
        self._check_ready()
        return float(np.sum(self._innov**2 / self._S))

    # --- API --------------------------------------------------------------------------------------------
    def measure(self, true_pos: Any) -> np.ndarray:
        """One noisy measurement ``true_pos + N(0, meas_std^2 I)`` (3,) [m] from the generator given at reset."""
        p = vec3("true_pos", true_pos)
        if self._rng is None:
            raise RuntimeError("call reset(true_pos, rng) before measure()/update()")
        return p + self.meas_std * self._rng.standard_normal(3)

    def reset(self, true_pos: Any, rng: np.random.Generator | None = None) -> None:
        """Initialize from a first noisy measurement of ``true_pos`` (3,) [m]; velocity 0.

        ``rng`` is used for all later measurement draws (None: fresh entropy).  The covariance starts at
        ``diag(init_pos_std^2, init_vel_std^2)`` per axis.
        """
        p = vec3("true_pos", true_pos)
        if rng is None:
            rng = np.random.default_rng()
        elif not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator or None, got {type(rng).__name__}")
        self._rng = rng
        z = self.measure(p)
        self._x = np.zeros((3, 2))
        self._x[:, 0] = z
        self._P = np.zeros((3, 2, 2))
        self._P[:, 0, 0] = self.init_pos_std**2
        self._P[:, 1, 1] = self.init_vel_std**2
        self._P_prior = np.zeros((3, 2, 2))
        self._innov = np.zeros(3)
        self._S = np.zeros(3)
        self._ready = True

    def update(self, true_pos: Any) -> tuple[np.ndarray, np.ndarray]:
        """Draw a measurement of ``true_pos`` (3,) [m], predict by ``dt`` and update.

        Returns ``(est_pos (3,) [m], est_vel (3,) [m/s])`` (copies).
        """
        return self.update_with_measurement(self.measure(true_pos))

    def update_with_measurement(self, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """Predict by ``dt`` and update with a given position measurement ``z`` (3,) [m] (no noise drawn).

        Returns ``(est_pos (3,), est_vel (3,))``.
        """
        z = vec3("z", z)
        self._check_ready()
        F, Q = self._F, self._Q
        x_pred = self._x @ F.T  # (3, 2)
        P_pred = F @ self._P @ F.T + Q  # (3, 2, 2)
        S = P_pred[:, 0, 0] + self._R  # (3,)
        K = P_pred[:, :, 0] / S[:, None]  # (3, 2)
        nu = z - x_pred[:, 0]
        x = x_pred + K * nu[:, None]
        if self.meas_std == 0.0:
            x[:, 0] = z  # perfect measurement: the estimate is the measurement itself
        I_KH = np.zeros((3, 2, 2))
        I_KH[:, 0, 0] = self._R / S  # = 1 - K_p without the cancellation
        I_KH[:, 1, 0] = -K[:, 1]
        I_KH[:, 1, 1] = 1.0
        P = I_KH @ P_pred @ np.swapaxes(I_KH, 1, 2) + self._R * K[:, :, None] * K[:, None, :]
        self._x = x
        self._P = 0.5 * (P + np.swapaxes(P, 1, 2))
        self._P_prior = P_pred
        self._innov = nu
        self._S = S
        return x[:, 0].copy(), x[:, 1].copy()

    def predict(self, horizon: float) -> tuple[np.ndarray, np.ndarray]:
        """Extrapolated ``(pos (3,), vel (3,))`` at ``horizon`` [s] >= 0 ahead under the CV model (no state change)."""
        h = nonnegative("horizon", horizon)
        self._check_ready()
        return self._x[:, 0] + h * self._x[:, 1], self._x[:, 1].copy()

    # --- helpers ----------------------------------------------------------------------------------------
    def _check_ready(self) -> None:
        if not self._ready:
            raise RuntimeError("call reset(true_pos, rng) first")

    @staticmethod
    def _to6(P: np.ndarray) -> np.ndarray:
        out = np.zeros((6, 6))
        idx = np.arange(3)
        out[idx, idx] = P[:, 0, 0]
        out[idx, idx + 3] = P[:, 0, 1]
        out[idx + 3, idx] = P[:, 1, 0]
        out[idx + 3, idx + 3] = P[:, 1, 1]
        return out
