"""The thesis's constants, in one place, each with its unit and its source in the thesis.

Numbers quoted from the thesis keep the thesis's own values, even where a modern value differs
(the book compares them with IGRF-14 in the field chapter).
"""

from __future__ import annotations

import numpy as np

#: Earth's equatorial radius used by the thesis, km (thesis §2.2, below eq. 2.1).
EARTH_RADIUS_KM: float = 6378.140

#: Orbit altitude, km (thesis §2.2: r = 6378.140 + 550 = 6928.140 km).
ALTITUDE_KM: float = 550.0

#: Dipole strength M_D = mu0 m / (4 pi), T m^3 (the thesis writes Wb m; thesis §2.2).
DIPOLE_MOMENT_T_M3: float = 7.86e15

#: Orbit inclination i, degrees (thesis §2.2, printed "80 + n = 85").
INCLINATION_DEG: float = 85.0

#: Tilt of the geomagnetic axis from the rotation axis, delta, degrees (thesis §2.2).
DIPOLE_TILT_DEG: float = 11.4

#: Angle lambda* between the ascending node and the dipole's meridian, degrees (thesis §2.2).
LAMBDA_STAR_DEG: float = 15.0

#: The "true" magnetometer bias of Tables 5.2 and 5.3, gauss (10 % of eq. 2.1 at u = 1 deg).
TRUE_BIAS_G: np.ndarray = np.array([0.0227, 0.0065, 0.0016])

#: Earth's gravitational parameter, km^3/s^2 (WGS-84; not from the thesis, used to advance u).
EARTH_MU_KM3_S2: float = 398600.4418

#: Earth's rotation rate, rad/s (WGS-84; not from the thesis, used in the IGRF comparison).
EARTH_ROTATION_RAD_S: float = 7.2921150e-5

#: Reference radius of the IGRF spherical-harmonic model, km.
IGRF_REFERENCE_RADIUS_KM: float = 6371.2

#: Conversion factors from each supported field unit to tesla.
TESLA_PER_UNIT: dict[str, float] = {"T": 1.0, "G": 1e-4, "nT": 1e-9}

TRUE_BIAS_G.setflags(write=False)

# --- Chapter 3 and section 5.1: the ANN heading calibration -------------------------------

#: Hidden neurons of the thesis's two-layer network (§5.1).
ANN_HIDDEN_NEURONS: int = 5

#: Standard deviation of the noise added on the x component, as a fraction (§5.1: "3.5 %").
ANN_NOISE_FRACTION_X: float = 0.035

#: Range of the random scale factors on x and y, dimensionless (§5.1).
ANN_SCALE_RANGE: tuple[float, float] = (0.5, 1.0)

#: The example of the thesis's Figs 5.1-5.4: biases (G), scale factors, declination (deg),
#: pitch theta and roll phi (deg).
ANN_EXAMPLE: dict[str, float] = {
    "bias_x": 6.2945e-4,
    "bias_y": 8.1158e-4,
    "scale_x": 0.5635,
    "scale_y": 0.9567,
    "declination_deg": -9.59,
    "pitch_deg": 11.7,
    "roll_deg": 9.76,
}

#: Table 5.1's averages over its ten trials: mean and RMS heading error, deg.
TABLE_5_1_MEAN_ERROR_DEG: float = -0.05909
TABLE_5_1_RMS_ERROR_DEG: float = 2.48567

# --- Section 5.2: the attitude model (eq. 5.1) and the estimators ---------------------------

#: Momentum-wheel angular momentum H_m, N m s (eq. 5.1).
WHEEL_MOMENTUM_NMS: float = 0.85

#: Orbital rate omega_orb, rad/s (eq. 5.1).
ORBIT_RATE_RAD_S: float = 0.00111

#: Principal moments of inertia (J_x, J_y, J_z), kg m^2 (eq. 5.1).
INERTIA_KG_M2: tuple[float, float, float] = (983.0, 985.0, 84.0)

#: Integration step Delta t, s (eq. 5.1).
TIME_STEP_S: float = 2.5

#: External disturbance torques (x, y, z), N m (eq. 5.1).
DISTURBANCE_TORQUE_NM: tuple[float, float, float] = (1e-6, -1e-6, 5e-4)

#: Initial state [phi, theta, psi (rad), omega_x, omega_y, omega_z (rad/s)] (§5.2).
INITIAL_STATE: tuple[float, ...] = (-0.02, 0.02, 0.006, 0.0002, 0.0002, 0.0002)

#: Steps per run and trials per table (§5.2, Tables 5.2-5.3).
STEPS_PER_TRIAL: int = 600
TRIALS_PER_TABLE: int = 10

#: EKF tuning (§5.2.2): P0 = 10 I, Q = 0.001 I, R = diag(s_att^2 x3, s_rate^2 x3). The unit of
#: the two sigmas is not printed (radians or degrees: an open question of the text).
EKF_P0_SCALE: float = 10.0
EKF_Q_SCALE: float = 0.001
EKF_SIGMA_ATTITUDE: float = 0.0289
EKF_SIGMA_RATE: float = 0.0069

#: Standard deviation of the prior on a magnetometer bias, G: a tenth of the field's 0.5 G scale
#: (our choice; the thesis's nine-state filter does not exist).
BIAS_P0_STD_G: float = 0.05

#: P0 of the nine-state bias EKF (attitude, rates, bias), variances: the thesis's 10 on the six
#: attitude states (rad^2, (rad/s)^2) and BIAS_P0_STD_G^2 on the bias (G^2).
BIAS_EKF_P0_DIAG: tuple[float, ...] = (EKF_P0_SCALE,) * 6 + (BIAS_P0_STD_G**2,) * 3

#: An informed prior for the nine-state EKF, standard deviations: 0.1 rad on the angles,
#: 1e-3 rad/s on the rates, BIAS_P0_STD_G on the bias (the EKF chapter's "informed P0").
INFORMED_P0_STD: tuple[float, ...] = (0.1,) * 3 + (1e-3,) * 3 + (BIAS_P0_STD_G,) * 3

#: The unscented filters' sigma-point parameters alpha, beta, kappa by default: Wan and van der
#: Merwe's scaled points as filterpy's ``MerweScaledSigmaPoints`` is usually set (not from the thesis).
UKF_ALPHA: float = 1e-3
UKF_BETA: float = 2.0
UKF_KAPPA: float = 0.0

#: The real-time calibration's default prior (not from the thesis): standard deviations of
#: REALTIME_P0_BIAS_FRACTION of the mean reference magnitude on each bias component and
#: REALTIME_P0_D_STD on each entry of D (dimensionless).
REALTIME_P0_BIAS_FRACTION: float = 0.1
REALTIME_P0_D_STD: float = 0.05

#: Gyro (attitude) error of Table 5.3: 0.0289 randn, degrees as printed.
TABLE_5_3_ATTITUDE_NOISE_DEG: float = 0.0289


def thesis_tables() -> dict:
    """Tables 5.1-5.3 of the thesis as printed (a fresh copy each call).

    Keys ``table_5_1`` (ten trial rows: biases in G, scale factors, declination, mean and RMS
    heading error in deg), ``table_5_2`` and ``table_5_3`` (per method and component: per-trial
    bias estimates, mean, true value, error = true - mean, in G), ``units`` and ``note``.
    """
    import json
    from importlib import resources

    return json.loads(resources.files("magcal_lite").joinpath("data/thesis_tables.json").read_text(encoding="utf-8"))

# --- Attitude determination and its error budget (beyond the thesis's simulations) ----------

#: Accuracy of a sun sensor, deg (thesis Table 2.1: 1 arc-minute).
SUN_SENSOR_ACCURACY_DEG: float = 1.0 / 60.0

#: Accuracy of a magnetometer as an attitude sensor, deg (thesis Table 2.1: 1 deg).
MAGNETOMETER_ACCURACY_DEG: float = 1.0

#: mu0 / (4 pi), T m / A (SI; 1e-7 exactly before the 2019 redefinition, 1 + 5.5e-10 times it since).
MU0_OVER_4PI_T_M_PER_A: float = 1e-7

#: The Sun's angle out of the orbit plane (beta angle) in the budget, deg. Not from the thesis,
#: which has no Sun: a mid value for an 85 deg orbit, whose beta angle wanders over the year.
BUDGET_SUN_BETA_DEG: float = 30.0

#: Argument of latitude of the Sun's projection on the orbit plane in the budget, deg (our
#: choice: the eclipse is then centred on u = 270 deg, after the thesis's quarter orbit from 1 deg).
BUDGET_SUN_U_DEG: float = 90.0
