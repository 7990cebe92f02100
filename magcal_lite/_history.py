"""What a filter did over a run: the one history type of the course's filters, and the loop
that records it for the filter objects (``magcal_lite.ekf``, ``ukf``, ``realtime_calibration``).

The public names are ``magcal_lite.kalman.FilterRun`` (also ``magcal_lite.ekf.FilterHistory``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from magcal_lite._consistency import quadratic_form

__all__ = ["FilterRun", "record_run"]


@dataclass(frozen=True)
class FilterRun:
    """What a filter did over a measurement sequence (one trial, or ``(trials, ...)`` batched).

    The one history type of the course's filters: :func:`run_filter` and :func:`run_filter_batch`
    fill the first eight fields, ``magcal_lite.ekf.run_filter`` and ``magcal_lite.ukf.run_filter``
    (which advance a filter object and also record its start) fill ``x``, ``P_diag``, ``y``,
    ``nis``, ``updated``, ``nees`` and ``roll_crossings``; a field a run does not record is None.
    ``magcal_lite.ekf.FilterHistory`` is this class.

    Attributes
    ----------
    x : numpy.ndarray, shape ([trials,] steps, n) or ([trials,] steps + 1, n)
        The a posteriori estimates, one per measurement; the object runs put the initial
        estimate x0 first (steps + 1 rows).
    P : numpy.ndarray, shape ([trials,] steps, n, n), or None
        Their covariances.
    x_prior, P_prior : numpy.ndarray or None
        The a priori (predicted) estimates and covariances, shapes of ``x`` and ``P``.
    y : numpy.ndarray, shape ([trials,] steps, m)
        Innovations z - h(x-); NaN where the update was skipped.
    S : numpy.ndarray, shape ([trials,] steps, m, m), or None
        Innovation covariances.
    nis : numpy.ndarray, shape ([trials,] steps)
        Normalised innovation squared y^T S^-1 y; NaN where the update was skipped.
    updated : numpy.ndarray of bool, shape ([trials,] steps)
        False where the measurement held NaN and the update was skipped.
    P_diag : numpy.ndarray, shape of ``x``
        The variances (diagonal of P), in the squared units of the states (from ``P`` when not given).
    nees : numpy.ndarray, shape ([trials,] steps + 1), or None
        Normalised estimation error squared against the truth given to the run, from x0 on.
    roll_crossings : numpy.ndarray of int, shape ([trials,]), or None
        For a filter with a ``roll_index``: how many times its roll estimate crossed +/-90 deg
        (cos phi changed sign between steps), the singularity of eq. 5.1.
    """

    x: NDArray[np.float64]
    P: NDArray[np.float64] | None = None
    x_prior: NDArray[np.float64] | None = None
    P_prior: NDArray[np.float64] | None = None
    y: NDArray[np.float64] | None = None
    S: NDArray[np.float64] | None = None
    nis: NDArray[np.float64] | None = None
    updated: NDArray[np.bool_] | None = None
    P_diag: NDArray[np.float64] | None = None
    nees: NDArray[np.float64] | None = None
    roll_crossings: NDArray[np.int64] | None = None

    def __post_init__(self) -> None:
        if self.P_diag is None and self.P is not None:
            object.__setattr__(self, "P_diag", np.diagonal(self.P, axis1=-2, axis2=-1))


def record_run(kf: Any, z: NDArray[np.float64], truth: NDArray[np.float64] | None,
               step: Callable[[int, NDArray[np.float64]], bool], roll_index: int | None = None) -> FilterRun:
    """Advance the filter object ``kf`` through ``z`` (lead + (n_steps, m)) and record what it did.

    ``step(k, z_k)`` runs step k = 1 ... n_steps (a prediction and an update) and returns whether
    the update was applied; ``kf.y`` and ``kf.nis`` are then recorded. ``kf.x`` and the diagonal
    of ``kf.P`` are recorded from x0 on, and the NEES against ``truth`` (lead + (n_steps + 1, n))
    when given. With ``roll_index`` the crossings of that angle through +/-90 deg are counted.
    """
    lead, n = kf.x.shape[:-1], kf.x.shape[-1]
    n_steps, m = z.shape[-2:]
    xs, pd = np.empty(lead + (n_steps + 1, n)), np.empty(lead + (n_steps + 1, n))
    ys, nis = np.full(lead + (n_steps, m), np.nan), np.full(lead + (n_steps,), np.nan)
    nees = np.empty(lead + (n_steps + 1,)) if truth is not None else None
    diag = np.arange(n)

    def record(k: int) -> None:
        xs[..., k, :], pd[..., k, :] = kf.x, kf.P[..., diag, diag]
        if nees is not None:
            nees[..., k] = quadratic_form(truth[..., k, :] - kf.x, kf.P)

    record(0)
    for k in range(1, n_steps + 1):
        if step(k, z[..., k - 1, :]):
            ys[..., k - 1, :], nis[..., k - 1] = kf.y, kf.nis
        record(k)
    crossings = None
    if roll_index is not None:
        side = np.cos(xs[..., roll_index]) > 0
        crossings = np.count_nonzero(side[..., 1:] != side[..., :-1], axis=-1)
    return FilterRun(x=xs, P_diag=pd, y=ys, nis=nis, updated=~np.isnan(z).any(axis=-1), nees=nees,
                     roll_crossings=crossings)
