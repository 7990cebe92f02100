r"""Where the numbers of the thesis's Table 5.1 come from: MATLAB's default random stream.

Defined in the chapter "Neural networks and the ANN heading calibration" (its page
``book/ann_table_5_1.md``).

The bias and scale-factor columns of Table 5.1 are draws ``r`` of MATLAB's default ``rand``
stream (:class:`magcal_lite.matlab_random.MatlabRandom`, MT19937 seeded 5489), mapped by

.. math::

    S = 10^{-3}\,(2r - 1)\ \text{G}, \qquad SF = 0.5 + 0.5\,r,

four consecutive draws per trial in the order S_x, S_y, SF_x, SF_y. Draws 0-3 give the worked
example of the thesis's Figs 5.1-5.4; the run behind the table spends :data:`DRAWS_PER_TRIAL`
draws per trial, trial t starting at draw :data:`FIRST_TRIAL_DRAW` + 977 t, and its ten printed
rows are the trials :data:`PRINTED_TRIALS`. The functions here find that structure from the
printed numbers alone (:func:`locate_rows`, :func:`block_structure`), so that the book can
compute the evidence rather than assert it; ``data/table_5_1_stream.json`` keeps the result.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import reduce
from importlib import resources
from math import gcd

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_count, as_float_array, as_scalar
from magcal_lite.matlab_random import matlab_uniform_stream

__all__ = [
    "FIRST_TRIAL_DRAW",
    "DRAWS_PER_TRIAL",
    "PRINTED_TRIALS",
    "PARAMETER_KEYS",
    "stream_record",
    "stream_rows",
    "parameters_from_draws",
    "trial_parameters",
    "RowMatch",
    "locate_rows",
    "BlockStructure",
    "block_structure",
]

#: Index of the first draw of trial 0 of the run behind Table 5.1.
FIRST_TRIAL_DRAW: int = 29_576
#: Draws of MATLAB's ``rand`` stream that one trial of that run consumes.
DRAWS_PER_TRIAL: int = 977
#: The trials (0-based, in the order of the run) that the table's ten rows print.
PRINTED_TRIALS: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 7, 10, 14)
#: The order in which a trial draws its four parameters.
PARAMETER_KEYS: tuple[str, ...] = ("bias_x", "bias_y", "scale_x", "scale_y")


def stream_record() -> dict:
    """The contents of ``data/table_5_1_stream.json`` (a fresh copy each call)."""
    text = resources.files("magcal_lite").joinpath("data/table_5_1_stream.json").read_text(encoding="utf-8")
    return json.loads(text)


def stream_rows() -> list[dict]:
    """Table 5.1's rows as drawn: full-precision biases (G) and scale factors, printed declinations."""
    return stream_record()["rows"]


def parameters_from_draws(draws: ArrayLike) -> NDArray[np.float64]:
    """Map draws ``(..., 4)`` of the stream to (S_x G, S_y G, SF_x, SF_y), the thesis's maps."""
    r = as_float_array(draws, "draws")
    if r.ndim < 1 or r.shape[-1] != 4:
        raise ValueError(f"draws must have shape (..., 4): S_x, S_y, SF_x, SF_y; got {r.shape}")
    if np.any((r <= 0) | (r >= 1)):
        raise ValueError("draws must lie in (0, 1), as MATLAB's rand does")
    return np.concatenate([1e-3 * (2.0 * r[..., :2] - 1.0), 0.5 + 0.5 * r[..., 2:]], axis=-1)


def trial_parameters(trials: ArrayLike) -> NDArray[np.float64]:
    """(S_x G, S_y G, SF_x, SF_y) of any trials of the run, printed or not, shape (n, 4)."""
    t = np.atleast_1d(np.asarray(trials))
    if t.ndim != 1 or t.size == 0 or not np.issubdtype(t.dtype, np.integer) or np.any(t < 0):
        raise ValueError(f"trials must be non-negative integers; got {trials!r}")
    last = int(t.max())
    stream = matlab_uniform_stream(DRAWS_PER_TRIAL * last + 4, start=FIRST_TRIAL_DRAW)
    first = DRAWS_PER_TRIAL * t
    return parameters_from_draws(stream[first[:, None] + np.arange(4)])


@dataclass(frozen=True)
class RowMatch:
    """Where one printed row of Table 5.1 lies in the stream.

    Attributes
    ----------
    row : int
        The table's row number, 1-10.
    positions : tuple of int
        Every draw index k at which draws k..k+3 give the row's four values to the printed
        rounding (an empty tuple: the row is nowhere in the searched draws).
    misprinted : tuple of str
        The bias columns whose printed value is ten times the drawn one at the (first) match.
    """

    row: int
    positions: tuple[int, ...]
    misprinted: tuple[str, ...]


def _matches(draws: NDArray[np.float64], printed: NDArray[np.float64], half_ulp: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Per column and position: does the drawn parameter round to the printed one?"""
    params = parameters_from_draws(draws)
    return np.abs(params - printed) <= half_ulp * (1 + 1e-9)


def locate_rows(
    printed_rows: list[dict], n_draws: int = 50_000, *, seed: int = 5489
) -> list[RowMatch]:
    """Search the first ``n_draws`` draws of the stream for every row of the printed
    table.

    A row matches at draw k when each of its four printed values is draw k + j mapped
    by the thesis's maps and rounded as printed (biases to 1e-8 G, i.e. four decimals
    in units of 1e-4 G; scale factors to four decimals). A bias printed ten times too
    large (the mantissa of a value below 1e-4 G copied into the 1e-4 column) also
    counts, and is reported in
    :attr:`RowMatch.misprinted`.

    Parameters
    ----------
    printed_rows : list of dict
        Rows with keys ``bias_x``, ``bias_y`` (G), ``scale_x``, ``scale_y``, as in
        ``constants.thesis_tables()["table_5_1"]["rows"]``.
    n_draws : int
        How many draws of the stream to search, from draw 0.
    seed : int
        The stream's seed (5489 is MATLAB's default).
    """
    n = as_count(n_draws, "n_draws", minimum=4)
    stream = matlab_uniform_stream(n, seed=seed)
    windows = np.lib.stride_tricks.sliding_window_view(stream, 4)
    half = np.array([0.5e-8, 0.5e-8, 0.5e-4, 0.5e-4])
    out = []
    for k, row in enumerate(printed_rows):
        try:
            printed = np.array([float(row[key]) for key in PARAMETER_KEYS])
        except (KeyError, TypeError, ValueError):
            raise ValueError(
                f"printed_rows[{k}] must hold numbers {', '.join(PARAMETER_KEYS)}"
            ) from None
        plain = _matches(windows, printed, half)
        tenth = _matches(
            windows,
            printed * np.array([0.1, 0.1, 1, 1]),
            half * np.array([0.1, 0.1, 1, 1]),
        )
        ok = np.all(plain | tenth, axis=1)
        positions = tuple(int(p) for p in np.flatnonzero(ok))
        misprinted: tuple[str, ...] = ()
        if positions:
            first = positions[0]
            misprinted = tuple(
                key
                for j, key in enumerate(PARAMETER_KEYS[:2])
                if not plain[first, j]
            )
        out.append(RowMatch(k + 1, positions, misprinted))
    return out


@dataclass(frozen=True)
class BlockStructure:
    """The run behind the table, inferred from where its rows lie in the stream.

    Attributes
    ----------
    draws_per_trial : int
        The greatest common divisor of the gaps between the rows' positions.
    first_trial_draw : int
        The position of the first row (taken as trial 0).
    trials : tuple of int
        The trial number of each row: (position - first_trial_draw) / draws_per_trial.
    missing : tuple of int
        Trials between the first and the last printed one that the table does not print.
    """

    draws_per_trial: int
    first_trial_draw: int
    trials: tuple[int, ...]
    missing: tuple[int, ...]


def block_structure(positions: ArrayLike) -> BlockStructure:
    """Infer the block length and the trial numbers from the rows' stream positions."""
    p = np.asarray(positions)
    if p.ndim != 1 or p.size < 2 or not np.issubdtype(p.dtype, np.integer) or np.any(np.diff(p) <= 0):
        raise ValueError(f"positions must be two or more increasing integers; got {positions!r}")
    gaps = [int(g) for g in np.diff(p)]
    length = reduce(gcd, gaps)
    trials = tuple(int(v) for v in (p - p[0]) // length)
    missing = tuple(sorted(set(range(trials[-1] + 1)) - set(trials)))
    return BlockStructure(length, int(p[0]), trials, missing)


@dataclass(frozen=True)
class NoiseScan:
    """The RMS heading error that noise built from the stream itself would give, offset by offset.

    Attributes
    ----------
    offsets : numpy.ndarray, shape (n_offsets,)
        First draw of the noise within each trial's block (the block's draw 0 is S_x).
    transform : str
        ``"uniform"`` (unit-variance sqrt(3) (2r - 1)), ``"normal"`` (the inverse normal
        distribution function of r) or ``"box-muller"`` (sqrt(-2 ln r1) cos(2 pi r2) from each
        pair of draws, two draws a normal).
    rms_error_deg : numpy.ndarray, shape (n_offsets, n_rows)
        The RMS heading error of each printed row under that noise, deg.
    """

    offsets: NDArray[np.int64]
    transform: str
    rms_error_deg: NDArray[np.float64]

    def worst_relative_deviation(self, printed_rms_deg: ArrayLike, rows: ArrayLike) -> NDArray[np.float64]:
        """Per offset, the largest over ``rows`` (0-based) of ``abs(RMS / printed RMS - 1)``."""
        printed = as_float_array(printed_rms_deg, "printed_rms_deg")
        idx = np.asarray(rows)
        return np.abs(self.rms_error_deg[:, idx] / printed[idx] - 1.0).max(axis=1)


def noise_from_stream_scan(transform: str = "uniform", *, n_headings: int = 360, noise_fraction: float = 0.035) -> NoiseScan:
    r"""Table 5.1's RMS errors if the noise on x were draws of the same stream at a fixed offset.

    For every offset o in the block (after the four parameter draws), row k's noise is draws
    o, o + 1, ... of its trial's block (n_headings or, for Box-Muller, twice as many), made
    unit-variance by ``transform`` and scaled
    by ``noise_fraction`` H; the errors of eq. 2.4, the noise and the row's declination give the
    inputs of a least-squares affine correction, scored on the same turn. The RMS of such a fit
    depends on the noise draws alone (the bias and the declination are removed exactly), so a
    match of the printed RMS at one offset would be a match to the printed rounding.
    """
    from scipy.special import ndtri

    from magcal_lite import ann_calibration as cal

    transforms = {"uniform": lambda r: np.sqrt(3.0) * (2.0 * r - 1.0), "normal": ndtri,
                  "box-muller": lambda r: np.sqrt(-2.0 * np.log(r[..., 0::2])) * np.cos(2.0 * np.pi * r[..., 1::2])}
    if transform not in transforms:
        raise ValueError(f"transform must be one of {', '.join(map(repr, transforms))}; got {transform!r}")
    if not as_scalar(noise_fraction, "noise_fraction") > 0:
        raise ValueError(f"noise_fraction must be > 0 (the noise's sd as a fraction of the horizontal field); got {noise_fraction}")
    per_normal = 2 if transform == "box-muller" else 1
    n = as_count(n_headings, "n_headings", minimum=4, maximum=(DRAWS_PER_TRIAL - 4) // per_normal)
    offsets = np.arange(4, DRAWS_PER_TRIAL - per_normal * n + 1)
    stream = matlab_uniform_stream(DRAWS_PER_TRIAL * (max(PRINTED_TRIALS) + 1), start=FIRST_TRIAL_DRAW)
    rows = cal.table_5_1_parameters()
    alpha = np.arange(n) * (360.0 / n)
    target = np.stack(cal.heading.horizontal_field(alpha, cal.HORIZONTAL_FIELD_G), -1)
    rms = np.empty((offsets.size, len(rows)))
    for k, trial in enumerate(PRINTED_TRIALS):
        noise = transforms[transform](stream[DRAWS_PER_TRIAL * trial + offsets[:, None] + np.arange(per_normal * n)])
        p = rows.trial(k)
        inputs = np.stack([cal.make_heading_data(p, rng=np.random.default_rng(0), n_headings=n, noise_fraction=0.0).measured] * offsets.size)
        # the noise enters x before the declination turns the vector: add it, turned the same way
        turn = np.exp(-1j * np.radians(p.declination_deg[0]))
        inputs = inputs + noise_fraction * cal.HORIZONTAL_FIELD_G * np.stack([noise * turn.real, noise * turn.imag], -1)
        a, c = cal.affine_lstsq(inputs, np.broadcast_to(target, inputs.shape))
        err = cal.heading_errors_deg(cal.apply_affine(inputs, a, c), alpha)
        rms[:, k] = np.sqrt(np.mean(err**2, axis=-1))
    return NoiseScan(offsets, transform, rms)
