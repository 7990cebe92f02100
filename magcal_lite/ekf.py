r"""The extended Kalman filter (thesis eqs. 4.26-4.34), a batched twin for Monte Carlo, and an
EKF whose state also holds the magnetometer bias.

Defined in the chapter "Satellite attitude and the extended Kalman filter" (``book/ekf.md``).

For :math:`x_k = f(x_{k-1}) + w_{k-1}`, :math:`z_k = h(x_k) + v_k`, :math:`w \sim \mathcal N(0, Q)`,
:math:`v \sim \mathcal N(0, R)`, one cycle is

.. math::

    \hat x^-_k &= f(\hat x_{k-1}), \qquad F = \partial f/\partial x\,|_{\hat x_{k-1}},
    \qquad P^-_k = F P_{k-1} F^\mathsf{T} + Q, \\
    y_k &= z_k - h(\hat x^-_k), \qquad H = \partial h/\partial x\,|_{\hat x^-_k},
    \qquad S_k = H P^-_k H^\mathsf{T} + R, \qquad K_k = P^-_k H^\mathsf{T} S_k^{-1}, \\
    \hat x_k &= \hat x^-_k + K_k y_k, \qquad
    P_k = (I - K_k H) P^-_k (I - K_k H)^\mathsf{T} + K_k R K_k^\mathsf{T}.

The covariance update is Joseph's form (thesis eq. 4.16), which stays symmetric and positive
definite in floating point; with the optimal gain it equals the thesis's (I - KH) P^- (eq. 4.34).

A measurement holding NaN (a telemetry gap) skips the update, as in :mod:`magcal_lite.kalman`:
the estimate and P stay the predicted ones, and the innovation and NIS of that step are NaN.
Units: Q and P0 are in the squared units of the states per entry (rad^2 for angles,
(rad/s)^2 for rates; Q per step), R in the squared units of the measurements.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import _kernels, attitude, kalman
from magcal_lite import constants as C
from magcal_lite._filter_checks import (FilterObject, Function, check_roll_index, check_run_inputs,
                                         measurement_functions, model_functions, model_result, state_indices)
from magcal_lite._filterpy_runs import ekf_filterpy_run as filterpy_run
from magcal_lite._history import record_run
from magcal_lite._validation import as_count, as_covariance, as_float_array, as_scalar, check_choice

__all__ = [
    "ExtendedKalmanFilter",
    "BatchExtendedKalmanFilter",
    "FilterHistory",
    "run_filter",
    "observability_rank",
    "filterpy_run",
    "thesis_filter",
    "BiasEKFModel",
    "bias_filter",
]



class ExtendedKalmanFilter(FilterObject):
    """The extended Kalman filter of eqs. 4.30-4.34, one state vector, Joseph-form update.

    Parameters
    ----------
    f : callable
        ``f(x)`` -> the predicted state, shape (n,) (eq. 4.26 without noise).
    F_jacobian : callable
        ``F_jacobian(x)`` -> df/dx at x, shape (n, n) (eq. 4.28).
    h : callable
        ``h(x)`` -> the predicted measurement, shape (m,) (eq. 4.27).
    H_jacobian : callable
        ``H_jacobian(x)`` -> dh/dx at x, shape (m, n) (eq. 4.29).
    Q : array_like, shape (n, n)
        Process-noise covariance, symmetric positive semi-definite.
    R : array_like, shape (m, m)
        Measurement-noise covariance, symmetric positive definite.
    x0 : array_like, shape (n,)
        Initial estimate.
    P0 : array_like, shape (n, n)
        Initial covariance, symmetric positive definite (the rule of every filter here,
        :func:`magcal_lite.kalman.initial_covariance`).
    roll_index : int, optional
        Index of an Euler roll angle in the state (rad), for counting in :func:`run_filter` the
        steps at which its estimate crosses +/-90 deg, the singularity of eq. 5.1 (default None:
        no roll angle).

    Q, P0 and R are in the squared units of the states and measurements (for eq. 5.1: rad^2 and
    (rad/s)^2; Q per step).

    Attributes
    ----------
    x, P : numpy.ndarray
        The current estimate and its covariance.
    f, F_jacobian, h, H_jacobian : callable
        The model functions given to the constructor.
    y, S, K, nis : numpy.ndarray or None
        Innovation, its covariance, the gain and the NIS of the last update (None before the
        first): the attributes of :class:`magcal_lite.kalman.KalmanFilter`.
    """

    def __init__(self, f: Function, F_jacobian: Function, h: Function, H_jacobian: Function,
                 Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike, *, roll_index: int | None = None) -> None:
        x = as_float_array(x0, "x0")
        if x.ndim != 1 or x.size == 0:
            raise ValueError(f"x0 must be a state vector of shape (n,); got shape {x.shape}")
        self._setup(f, F_jacobian, h, H_jacobian, Q, R, x, P0, roll_index, None)

    def _setup(self, f: object, F_jacobian: object, h: object, H_jacobian: object, Q: ArrayLike, R: ArrayLike,
               x: NDArray[np.float64], P0: ArrayLike, roll_index: int | None, n_trials: int | None) -> None:
        self.f, self.F_jacobian, self.h, self.H_jacobian = model_functions(f, F_jacobian, h, H_jacobian)
        n = x.shape[-1]
        self.Q = as_covariance(Q, "Q", n, definite=False)
        self.R = as_covariance(R, "R", definite=True)
        self._start(x.copy(), np.array(np.broadcast_to(kalman.initial_covariance(P0, n, n_trials), x.shape + (n,))))
        self.roll_index = check_roll_index(roll_index, n)

    def _jacobian(self, fn: Function, name: str, rows: int) -> NDArray[np.float64]:
        """``fn(x)``, checked: (rows, n), or one per trial (N, rows, n) for a batch."""
        shape = (rows, self.dim_x)
        return model_result(fn(self.x), name, shape, self.x.shape[:-1] + shape)

    def predict(self) -> None:
        """Time update, eqs. 4.30-4.31: x = f(x), P = F P F^T + Q with F at the old
        x."""
        F = self._jacobian(self.F_jacobian, "F_jacobian", self.dim_x)
        fx = model_result(self.f(self.x), "f", self.x.shape)
        self.x, self.P = kalman._predict(self.x, self.P, F, self.Q, fx=fx)

    def update(
        self,
        z: ArrayLike,
        h: Function | None = None,
        H_jacobian: Function | None = None,
    ) -> bool:
        """Measurement update, eqs. 4.32-4.34 in Joseph form; returns whether it was
        applied.

        After the update ``y``, ``S``, ``K`` and ``nis`` hold the innovation z -
        h(x-), its covariance, the gain and the NIS y^T S^-1 y.

        Parameters
        ----------
        z : array_like, shape (m,), or (N, m) for a batch
            The measurement. A row holding NaN (a telemetry gap) is skipped: x and P
            keep their predicted values, ``y`` and ``nis`` are NaN and ``K`` zero.
        h, H_jacobian : callable, optional
            Use these instead of the constructor's for this update (a time-varying
            measurement).

        Returns
        -------
        bool
            Whether the measurement was applied (in a batch: to at least one trial),
            as
            :meth:`magcal_lite.kalman.KalmanFilter.update` and the UKF's ``update``
            return.
        """
        m = self.dim_z
        lead = self.x.shape[:-1]
        z = as_float_array(z, "z", allow_nan=True)
        if z.shape != lead + (m,):
            raise ValueError(f"z must have shape {lead + (m,)}; got shape {z.shape}")
        hx = model_result((h or self.h)(self.x), "h", lead + (m,))
        H = self._jacobian(H_jacobian or self.H_jacobian, "H_jacobian", m)
        self.x, self.P, self.y, self.S, self.K, self.nis = kalman._update(
            self.x, self.P, z, H, self.R, hx=hx
        )
        return bool(not np.isnan(z).any(axis=-1).all())


class BatchExtendedKalmanFilter(ExtendedKalmanFilter):
    """Many independent extended Kalman filters stepped together, for Monte Carlo.

    The same equations and methods as :class:`ExtendedKalmanFilter`, vectorised over a leading
    axis of ``N`` trials. The four functions take states of shape (N, n): ``f`` -> (N, n),
    ``F_jacobian`` -> (N, n, n) or a common (n, n), ``h`` -> (N, m), ``H_jacobian`` -> (N, m, n)
    or a common (m, n). Q and R are common to all trials; ``y`` (N, m), ``S`` (N, m, m),
    ``K`` (N, n, m) and ``nis`` (N,) are those of each trial's last update.

    Parameters
    ----------
    f, F_jacobian, h, H_jacobian : callable
    Q : array_like, shape (n, n)
    R : array_like, shape (m, m)
    x0 : array_like, shape (N, n)
        Initial estimates, one row per trial.
    P0 : array_like, shape (n, n) or (N, n, n)
        Initial covariance (common, or one per trial), positive definite.
    roll_index : int, optional
        As for :class:`ExtendedKalmanFilter`.
    """

    def __init__(self, f: Function, F_jacobian: Function, h: Function, H_jacobian: Function,
                 Q: ArrayLike, R: ArrayLike, x0: ArrayLike, P0: ArrayLike, *, roll_index: int | None = None) -> None:
        x = as_float_array(x0, "x0")
        if x.ndim != 2 or 0 in x.shape:
            raise ValueError(f"x0 must have shape (N, n), one state per trial, N >= 1 and n >= 1;"
                             f" got shape {x.shape}")
        self._setup(f, F_jacobian, h, H_jacobian, Q, R, x, P0, roll_index, x.shape[0])

    @property
    def n_trials(self) -> int:
        """The number of trials N."""
        return self.x.shape[0]


#: The history of a run: :class:`magcal_lite.kalman.FilterRun`, the one history type of the filters.
FilterHistory = kalman.FilterRun


def run_filter(
    kf: ExtendedKalmanFilter | BatchExtendedKalmanFilter,
    measurements: ArrayLike,
    truth: ArrayLike | None = None,
    measurement_model: Callable[[int], tuple[Function, Function]] | None = None,
    *,
    backend: str = "auto",
) -> FilterHistory:
    """Run ``kf`` through a sequence of measurements: predict, then update, at each step.

    Parameters
    ----------
    kf : ExtendedKalmanFilter or BatchExtendedKalmanFilter
        The filter, at its initial state; it is advanced in place.
    measurements : array_like, shape (n_steps, m) or, batched, (N, n_steps, m)
        z_1 ... z_n; a row holding NaN skips that step's update (a telemetry gap).
    truth : array_like, optional, shape (n_steps + 1, n) or (N, n_steps + 1, n)
        True states x_0 ... x_n, for the NEES.
    measurement_model : callable, optional
        ``measurement_model(k)`` -> ``(h, H_jacobian)`` for step k = 1 ... n_steps, when the
        measurement function changes with time.
    backend : {"auto", "numba", "numpy"}
        How to run a batched filter: see ``magcal_lite._kernels`` ("auto": its compiled kernel
        where it knows the model and numba is installed; "numpy": the code of this module).
    """
    if not isinstance(kf, (ExtendedKalmanFilter, BatchExtendedKalmanFilter)):
        raise TypeError(f"kf must be an ExtendedKalmanFilter or BatchExtendedKalmanFilter; got {type(kf).__name__}")
    batch = isinstance(kf, BatchExtendedKalmanFilter)
    m = kf.R.shape[0]
    lead = (kf.x.shape[0],) if batch else ()
    n = kf.x.shape[-1]
    z, truth = check_run_inputs(measurements, truth, measurement_model, lead, n, m, "(h, H_jacobian)")
    _kernels.check_backend(backend)
    compiled = _kernels.run_ekf(kf, z, truth, measurement_model, backend) if batch else None
    if compiled is not None:                              # the compiled kernel ran it
        return compiled

    def step(k: int, z_k: NDArray[np.float64]) -> bool:
        kf.predict()
        h, H = measurement_functions(measurement_model, k)
        return kf.update(z_k, h, H)

    return record_run(kf, z, truth, step, kf.roll_index)


def thesis_filter(
    params: attitude.AttitudeParams | None = None,
    measured_states: Sequence[int] = (0, 1, 2, 3, 4, 5),
    sigma_unit: str = "deg",
    n_trials: int | None = None,
    *,
    q_scale: float = C.EKF_Q_SCALE,
    p0_scale: float = C.EKF_P0_SCALE,
) -> ExtendedKalmanFilter | BatchExtendedKalmanFilter:
    """The thesis's EKF of section 5.2.2 on eq. 5.1: EKF1 (all six states measured)
    or EKF2.

    H selects ``measured_states`` (EKF1: all six, H = I6; EKF2: the rates, (3, 4,
    5)); P0 = 10 I6, Q = 0.001 I6 (``p0_scale``, ``q_scale``: the named defaults of
    :mod:`magcal_lite.constants`), R = diag(sigma^2) of the measured states with the
    thesis's sigmas read in ``sigma_unit``; x0 = the initial state of ``params``. The
    thesis gives no units for P0 and Q; in the state's units they are 10 rad^2 and
    0.001 rad^2 per step for the angles, 10 (rad/s)^2 and 0.001 (rad/s)^2 per step
    for the rates. R is in rad^2 and (rad/s)^2, from the printed sigmas read in
    degrees by default. The filter counts roll crossings of +/-90 deg
    (``roll_index=0``).

    Parameters
    ----------
    params : AttitudeParams, optional
        The model (default: as printed).
    measured_states : sequence of int or 1-D integer array
    sigma_unit : {"deg", "rad"}
        How to read 0.0289 and 0.0069 (default degrees); see
        :func:`magcal_lite.attitude.thesis_measurement_std`.
    n_trials : int, optional
        Return a :class:`BatchExtendedKalmanFilter` of this many trials instead of
        one filter.
    q_scale, p0_scale : float
        Q = q_scale I6 and P0 = p0_scale I6 (default the thesis's 0.001 and 10).
    """
    p = attitude.AttitudeParams() if params is None else params
    if not isinstance(p, attitude.AttitudeParams):
        raise TypeError(f"params must be an AttitudeParams; got {type(p).__name__}")
    idx = list(state_indices(measured_states, "measured_states", allow_empty=False))
    H = np.eye(6)[idx]
    check_choice(sigma_unit, "sigma_unit", ("deg", "rad"))
    R = np.diag(attitude.thesis_measurement_std(sigma_unit)[idx] ** 2)
    q = as_scalar(q_scale, "q_scale", nonnegative=True)
    p0 = as_scalar(p0_scale, "p0_scale", positive=True)
    Q, P0, x0 = q * np.eye(6), p0 * np.eye(6), np.array(p.initial_state)

    def f(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return attitude.step(x, p)

    def F(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return attitude.jacobian(x, p)

    def h(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return x[..., idx]

    def H_jacobian(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return H

    if n_trials is None:
        return ExtendedKalmanFilter(f, F, h, H_jacobian, Q, R, x0, P0, roll_index=0)
    if (
        isinstance(n_trials, bool)
        or not isinstance(n_trials, (int, np.integer))
        or n_trials < 1
    ):
        raise ValueError(
            f"n_trials must be a positive integer or None; got {n_trials!r}"
        )
    batch = BatchExtendedKalmanFilter(
        f, F, h, H_jacobian, Q, R, np.tile(x0, (int(n_trials), 1)), P0, roll_index=0
    )
    # run_filter may then use the compiled kernel
    return _kernels.mark_attitude(batch, p, tuple(idx))


def observability_rank(F: ArrayLike, H: ArrayLike) -> int:
    """Rank of the observability matrix [H; H F; ...; H F^(n-1)] of a linearised model.

    Parameters
    ----------
    F : array_like, shape (n, n)
        State-transition Jacobian.
    H : array_like, shape (m, n)
        Measurement Jacobian.
    """
    F = as_float_array(F, "F")
    H = as_float_array(H, "H")
    if F.ndim != 2 or F.shape[0] != F.shape[1]:
        raise ValueError(f"F must be square; got shape {F.shape}")
    if H.ndim != 2 or H.shape[1] != F.shape[0]:
        raise ValueError(f"H must have shape (m, {F.shape[0]}); got shape {H.shape}")
    blocks, block = [], H
    for _ in range(F.shape[0]):
        blocks.append(block)
        block = block @ F
    return int(np.linalg.matrix_rank(np.vstack(blocks)))


@dataclass(frozen=True)
class BiasEKFModel:
    """The attitude model of eq. 5.1 augmented with a constant magnetometer bias (9 states).

    State [phi, theta, psi, omega_x, omega_y, omega_z, b_x, b_y, b_z]; the bias in the unit of
    ``reference_field`` (gauss in the book). The measurement at step k is the measured subset
    of the six attitude states followed by the magnetometer, z = [x[idx], A(x) M_k + b].

    Parameters
    ----------
    params : AttitudeParams
        The attitude model (its ``dcm_form`` is used for A).
    reference_field : array_like, shape (n_steps + 1, 3)
        The reference field M_k in the orbit frame at k = 0 ... n_steps.
    measured_states : sequence of int
        Which of the six attitude states are measured: (0, ..., 5) for EKF1, (3, 4, 5) for EKF2,
        () for the magnetometer alone.
    """

    params: attitude.AttitudeParams
    reference_field: NDArray[np.float64]
    measured_states: tuple[int, ...] = (0, 1, 2, 3, 4, 5)

    def __post_init__(self) -> None:
        if not isinstance(self.params, attitude.AttitudeParams):
            raise TypeError(f"params must be an AttitudeParams; got {type(self.params).__name__}")
        ref = as_float_array(self.reference_field, "reference_field")
        if ref.ndim != 2 or ref.shape[1] != 3:
            raise ValueError(f"reference_field must have shape (n_steps + 1, 3); got shape {ref.shape}")
        ref = ref.copy()
        ref.setflags(write=False)
        object.__setattr__(self, "reference_field", ref)
        object.__setattr__(self, "measured_states", state_indices(self.measured_states, "measured_states",
                                                                    allow_empty=True))

    @property
    def dim_z(self) -> int:
        """Measurements per step: the measured states and three magnetometer axes."""
        return len(self.measured_states) + 3

    def f(self, x: ArrayLike) -> NDArray[np.float64]:
        """Eq. 5.1 for the first six states; the bias stays constant. Shape (..., 9)."""
        x = _nine(x)
        return np.concatenate([attitude.step(x[..., :6], self.params), x[..., 6:]], axis=-1)

    def F_jacobian(self, x: ArrayLike) -> NDArray[np.float64]:
        """Block-diagonal Jacobian diag(attitude.jacobian, I3), shape (..., 9, 9)."""
        x = _nine(x)
        F = np.zeros(x.shape[:-1] + (9, 9))
        F[..., :6, :6] = attitude.jacobian(x[..., :6], self.params)
        F[..., 6:, 6:] = np.eye(3)
        return F

    def _field(self, k: int) -> NDArray[np.float64]:
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < len(self.reference_field):
            raise ValueError(f"k must be a step index 0 ... {len(self.reference_field) - 1}; got {k!r}")
        return self.reference_field[k]

    def h(self, x: ArrayLike, k: int) -> NDArray[np.float64]:
        """Predicted measurement [x[idx], A(x) M_k + b] at step k, shape (..., dim_z)."""
        x = _nine(x)
        M = self._field(k)
        A = attitude._dcm((x[..., 0], x[..., 1], x[..., 2]), self.params.dcm_form)
        mag = A @ M + x[..., 6:]
        return np.concatenate([x[..., list(self.measured_states)], mag], axis=-1)

    def H_jacobian(self, x: ArrayLike, k: int) -> NDArray[np.float64]:
        """dh/dx at step k, shape (..., dim_z, 9)."""
        x = _nine(x)
        M = self._field(k)
        q = len(self.measured_states)
        H = np.zeros(x.shape[:-1] + (q + 3, 9))
        for row, i in enumerate(self.measured_states):
            H[..., row, i] = 1.0
        dA = attitude._dcm_partials(
            (x[..., 0], x[..., 1], x[..., 2]), self.params.dcm_form
        )
        H[..., q:, :3] = np.swapaxes(dA @ M, -1, -2)     # column j: dA/d(angle j) M
        H[..., q:, 6:] = np.eye(3)
        return H

    def measurement_model(self, k: int) -> tuple[Function, Function]:
        """``(h, H_jacobian)`` at step k, as functions of the state alone (for :func:`run_filter`)."""
        self._field(k)
        return (lambda x: self.h(x, k)), (lambda x: self.H_jacobian(x, k))


def _nine(x: ArrayLike) -> NDArray[np.float64]:
    arr = as_float_array(x, "x")
    if arr.ndim == 0 or arr.shape[-1] != 9:
        raise ValueError(f"x must have shape (..., 9): six attitude states and three biases; got {arr.shape}")
    return arr


def bias_filter(model: BiasEKFModel, magnetometer_std: float, n_trials: int, *, sigma_unit: str = "deg",
                p0_diag: ArrayLike | None = None, q_state: ArrayLike = C.EKF_Q_SCALE,
                q_bias: float = 0.0) -> BatchExtendedKalmanFilter:
    """The nine-state EKF on ``model`` (attitude, rates and magnetometer bias) for ``n_trials`` trials.

    The one construction of this filter; run it with
    ``run_filter(kf, z, truth, measurement_model=model.measurement_model)``, ``z`` holding the
    measured states and the magnetometer, (N, n_steps, dim_z).

    Parameters
    ----------
    model : BiasEKFModel
    magnetometer_std : float
        Magnetometer noise per axis, in the unit of the model's reference field (G in the book).
    n_trials : int
    sigma_unit : {"deg", "rad"}
        How R reads the thesis's sigmas of the measured states
        (:func:`magcal_lite.attitude.thesis_measurement_std`).
    p0_diag : array_like, shape (9,), optional
        The variances of P0 (default :data:`magcal_lite.constants.BIAS_EKF_P0_DIAG`: the thesis's
        10 on the six attitude states and (0.05 G)^2 on the bias).
    q_state : float or array_like, shape (6,)
        Q on the six attitude states, rad^2 and (rad/s)^2 per step (default the thesis's 0.001).
    q_bias : float
        Q on the bias, per step (default 0: a constant bias).

    x0 is the model's initial state with no bias; the filter counts roll crossings (roll_index 0).
    """
    if not isinstance(model, BiasEKFModel):
        raise TypeError(f"model must be a BiasEKFModel; got {type(model).__name__}")
    idx = list(model.measured_states)
    check_choice(sigma_unit, "sigma_unit", ("deg", "rad"))
    s = as_scalar(magnetometer_std, "magnetometer_std", positive=True)
    p0 = np.array(C.BIAS_EKF_P0_DIAG if p0_diag is None else as_float_array(p0_diag, "p0_diag"), dtype=float)
    if p0.shape != (9,) or np.any(p0 <= 0):
        raise ValueError(f"p0_diag must hold nine positive variances; got {p0}")
    qs = as_float_array(q_state, "q_state")
    qb = as_scalar(q_bias, "q_bias")
    if qs.shape not in ((), (6,)) or np.any(qs < 0) or qb < 0:
        raise ValueError(f"q_state (one value or six) and q_bias must be variances >= 0 per step; got {qs} and {qb}")
    Q = np.diag(np.concatenate([np.broadcast_to(qs, 6), [qb] * 3]))
    R = np.diag(list(attitude.thesis_measurement_std(sigma_unit)[idx] ** 2) + [s**2] * 3)
    x0 = np.tile(list(model.params.initial_state) + [0.0] * 3, (as_count(n_trials, "n_trials"), 1))
    return BatchExtendedKalmanFilter(model.f, model.F_jacobian, lambda x: model.h(x, 0),
                                     lambda x: model.H_jacobian(x, 0), Q, R, x0, np.diag(p0), roll_index=0)
