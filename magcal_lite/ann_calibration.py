r"""The thesis's ANN heading calibration (§5.1, Table 5.1, Figs 5.1-5.4), rebuilt.

Defined in the chapter "Neural networks and the ANN heading calibration" (its pages
``book/ann_heading.md`` and ``book/ann_table_5_1.md``).

One trial, as the book reads the thesis (its reasons are in the chapter):

1. a full turn of ``n_headings`` headings alpha, evenly spaced over 360 deg; at each, the field of a
   level frame (horizontal strength H north, vertical Z down) is seen by a vehicle at that
   heading with pitch theta and roll phi, and projected back on the horizontal plane
   (:func:`magcal_lite.heading.tilt_compensate`): the targets (M_xH, M_yH). Eq. 2.2 with the
   true angles undoes the tilt exactly, so the targets are H (cos alpha, -sin alpha) whatever
   theta, phi and Z are (to rounding): the thesis's tilt angles are carried through but change
   nothing, and no tilt-angle error is modelled (the thesis lists none);
2. the 2-D errors of eq. 2.4 (:func:`magcal_lite.heading.apply_horizontal_errors`): scale
   factors SF and biases S (gauss); then noise on x (``noise_model``, 3.5 % of H by default);
3. a wrong declination delta added to the heading: the measured vector is turned so that its
   heading grows by delta. These rotated, distorted components are the network's inputs;
4. a 2-5-2 network with linear activations is trained by batch gradient descent on inputs and
   targets mapped to [-1, 1] (as MATLAB's toolbox does by default), and the heading of its
   outputs is compared with the true heading: the mean and RMS of the error, deg.

``make_heading_data(..., turn="orbit")`` builds the literal reading instead (eq. 2.1 along the
orbit, projected once by eq. 2.2), which the chapter tests and rejects. The parameters of
Table 5.1 come from :func:`table_5_1_parameters`, as MATLAB drew them
(:mod:`magcal_lite.table_5_1_stream`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite import ann, heading
from magcal_lite import field as fieldmodel
from magcal_lite.affine import affine_lstsq, apply_affine
from magcal_lite._validation import as_count, as_float_array, as_scalar, check_choice, check_rng, rng_keyword
from magcal_lite.constants import ANN_EXAMPLE, ANN_HIDDEN_NEURONS, ANN_NOISE_FRACTION_X, ANN_SCALE_RANGE, thesis_tables
from magcal_lite.rotations import rotation

__all__ = [
    "NOISE_MODELS",
    "HORIZONTAL_FIELD_G",
    "VERTICAL_FIELD_G",
    "TrialParameters",
    "HeadingData",
    "MinMaxScaling",
    "TrialErrors",
    "table_5_1_parameters",
    "draw_parameters",
    "make_heading_data",
    "affine_lstsq",
    "apply_affine",
    "train_calibration_net",
    "heading_errors_deg",
    "run_trials",
    "predicted_rms_error_deg",
]

#: How the "3.5 %" noise on x is applied: ``absolute``: N(0, (f H)^2) added to the measured x
#: after the scale factor; ``before_scale``: the same added to the true x before it;
#: ``relative``: the measured x multiplied by (1 + f N(0, 1)).
NOISE_MODELS: tuple[str, ...] = ("absolute", "before_scale", "relative")

#: Horizontal field strength H of the simulated turn, G (a mid-latitude value; not in the thesis).
HORIZONTAL_FIELD_G: float = 0.2
#: Vertical field Z, G (down). It enters only through the tilt of the vehicle, which the exact
#: tilt compensation removes, so it does not change the targets.
VERTICAL_FIELD_G: float = 0.4


@dataclass(frozen=True)
class TrialParameters:
    """Error parameters of one or more trials, as the columns of Table 5.1 (arrays of equal length).

    Attributes
    ----------
    bias_x, bias_y : numpy.ndarray
        Biases S_x, S_y, G.
    scale_x, scale_y : numpy.ndarray
        Scale factors SF_x, SF_y, dimensionless, non-zero.
    declination_deg : numpy.ndarray
        Wrong declination delta added to the heading, deg.
    """

    bias_x: NDArray[np.float64]
    bias_y: NDArray[np.float64]
    scale_x: NDArray[np.float64]
    scale_y: NDArray[np.float64]
    declination_deg: NDArray[np.float64]

    def __post_init__(self) -> None:
        names = ("bias_x", "bias_y", "scale_x", "scale_y", "declination_deg")
        arrays = [np.atleast_1d(as_float_array(getattr(self, n), n)) for n in names]
        for n, a in zip(names, arrays):
            if a.ndim != 1:
                raise ValueError(f"{n} must be 1-D (one value per trial); got shape {a.shape}")
            if a.shape != arrays[0].shape:
                raise ValueError(f"{n} has {a.shape[0]} trials but bias_x has {arrays[0].shape[0]}")
        if np.any(arrays[2] == 0) or np.any(arrays[3] == 0):
            raise ValueError("scale_x and scale_y must be non-zero")
        for n, a in zip(names, arrays):
            a.setflags(write=False)
            object.__setattr__(self, n, a)

    def __len__(self) -> int:
        return int(self.bias_x.shape[0])

    def trial(self, k: int) -> TrialParameters:
        """The parameters of trial ``k`` alone."""
        if not -len(self) <= k < len(self):
            raise IndexError(f"trial {k} out of range for {len(self)} trials")
        return TrialParameters(self.bias_x[k], self.bias_y[k], self.scale_x[k], self.scale_y[k], self.declination_deg[k])


@dataclass(frozen=True)
class HeadingData:
    """One trial's turn: true headings, the network's targets and inputs (all G or deg)."""

    heading_deg: NDArray[np.float64] = field(repr=False)
    target: NDArray[np.float64] = field(repr=False)
    distorted: NDArray[np.float64] = field(repr=False)
    measured: NDArray[np.float64] = field(repr=False)

    @property
    def measured_heading_deg(self) -> NDArray[np.float64]:
        """Heading of the network's inputs (errors and wrong declination included), deg."""
        return heading.heading_deg(self.measured[:, 0], self.measured[:, 1])

    @property
    def distorted_heading_deg(self) -> NDArray[np.float64]:
        """The alpha of eq. 2.3 from the distorted components, before the declination, deg."""
        return heading.heading_deg(self.distorted[:, 0], self.distorted[:, 1])


@dataclass(frozen=True)
class MinMaxScaling:
    """Per-column map of ``[lo, hi]`` onto ``[-1, 1]`` (MATLAB's ``mapminmax``) and back."""

    lo: NDArray[np.float64]
    hi: NDArray[np.float64]

    @classmethod
    def fit(cls, values: ArrayLike) -> MinMaxScaling:
        """The scaling of the columns of ``values`` (shape (n, d)); each column must vary."""
        v = as_float_array(values, "values")
        if v.ndim != 2:
            raise ValueError(f"values must be 2-D (n_samples, n_columns); got shape {v.shape}")
        lo, hi = v.min(axis=0), v.max(axis=0)
        if np.any(hi <= lo):
            raise ValueError("every column of values must take at least two different values")
        return cls(lo, hi)

    def _columns(self, values: ArrayLike, name: str) -> NDArray[np.float64]:
        v = as_float_array(values, name)
        if v.ndim < 1 or v.shape[-1] != self.lo.shape[0]:
            raise ValueError(f"{name} must have shape (..., {self.lo.shape[0]}), one column per fitted column; got {v.shape}")
        return v

    def apply(self, values: ArrayLike) -> NDArray[np.float64]:
        """Map to [-1, 1]; ``values`` has shape (..., d) with the d columns of the fit."""
        return 2.0 * (self._columns(values, "values") - self.lo) / (self.hi - self.lo) - 1.0

    def invert(self, scaled: ArrayLike) -> NDArray[np.float64]:
        """Map back from [-1, 1]; ``scaled`` has shape (..., d)."""
        return (self._columns(scaled, "scaled") + 1.0) * (self.hi - self.lo) / 2.0 + self.lo


@dataclass(frozen=True)
class TrialErrors:
    """Per-trial heading errors after calibration, deg (arrays, one value per trial)."""

    mean_error_deg: NDArray[np.float64]
    rms_error_deg: NDArray[np.float64]
    method: str

    @property
    def mean_of_means_deg(self) -> float:
        """Table 5.1's bottom-left number: the mean of the trials' mean errors."""
        return float(np.mean(self.mean_error_deg))

    @property
    def mean_of_rms_deg(self) -> float:
        """Table 5.1's bottom-right number: the (arithmetic) mean of the trials' RMS errors."""
        return float(np.mean(self.rms_error_deg))


def table_5_1_parameters(printed: bool = False) -> TrialParameters:
    """The ten parameter rows of the thesis's Table 5.1 (biases in G).

    Parameters
    ----------
    printed : bool
        False (default): the biases and scale factors as MATLAB drew them (its default stream,
        MT19937 seeded 5489; see :mod:`magcal_lite.table_5_1_stream`), to full precision, so
        with the two misprints of rows 5 and 9 corrected (printed ten times too large). True:
        the values exactly as the table prints them. The declinations are the printed ones in
        both cases: they are not draws of that stream.
    """
    if not isinstance(printed, bool):
        raise TypeError(f"printed must be True or False; got {type(printed).__name__}")
    keys = ("bias_x", "bias_y", "scale_x", "scale_y", "declination_deg")
    if printed:
        rows = thesis_tables()["table_5_1"]["rows"]
    else:
        from magcal_lite.table_5_1_stream import stream_rows

        rows = stream_rows()
    return TrialParameters(*(np.array([r[k] for r in rows]) for k in keys))


@rng_keyword(1)
def draw_parameters(
    n_trials: int,
    *,
    rng: np.random.Generator,
    bias_max_G: float = 1e-3,
    scale_range: tuple[float, float] = ANN_SCALE_RANGE,
    declination_max_deg: float = 25.0,
) -> TrialParameters:
    """Fresh random trials: biases U(-b, b) G, scale factors U(scale_range), declination U(-d, d) deg.

    The defaults span the ranges of Table 5.1's rows (its biases lie within 9e-4 G, its
    declinations within 25 deg); the thesis does not state its distributions.
    """
    check_rng(rng)
    as_count(n_trials, "n_trials")
    b = as_scalar(bias_max_G, "bias_max_G")
    d = as_scalar(declination_max_deg, "declination_max_deg")
    for name, value in (("bias_max_G", b), ("declination_max_deg", d)):
        if value < 0:
            raise ValueError(f"{name} is the half-width of a uniform draw and must be >= 0; got {value}")
    if isinstance(scale_range, (str, bytes)) or not hasattr(scale_range, "__len__") or len(scale_range) != 2:
        raise ValueError(f"scale_range must be a pair (lo, hi); got {scale_range!r}")
    lo, hi = (as_scalar(v, "scale_range") for v in scale_range)
    if not 0 < lo <= hi:
        raise ValueError(f"scale_range must be 0 < lo <= hi; got {scale_range}")
    bias = rng.uniform(-b, b, (2, n_trials))
    scale = rng.uniform(lo, hi, (2, n_trials))
    return TrialParameters(bias[0], bias[1], scale[0], scale[1], rng.uniform(-d, d, n_trials))


def _rotate_heading(x: NDArray[np.float64], y: NDArray[np.float64], delta_deg: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Turn (x, y) so that its heading atan2(-y, x) grows by delta."""
    z = (x + 1j * y) * np.exp(-1j * np.radians(delta_deg))
    return z.real, z.imag


@rng_keyword(1)
def make_heading_data(
    params: TrialParameters,
    *,
    rng: np.random.Generator,
    n_headings: int = 360,
    noise_fraction: float = ANN_NOISE_FRACTION_X,
    noise_model: str = "absolute",
    pitch_deg: float = ANN_EXAMPLE["pitch_deg"],
    roll_deg: float = ANN_EXAMPLE["roll_deg"],
    horizontal_field_G: float = HORIZONTAL_FIELD_G,
    vertical_field_G: float = VERTICAL_FIELD_G,
    turn: str = "vehicle",
) -> HeadingData:
    """One trial's data (steps 1-3 of the module docstring) for a single-trial
    ``params``.

    With ``turn="vehicle"`` (the book's reading) the targets are the tilt-compensated
    field of eq. 2.2 with the same pitch and roll that tilted it, so they equal ``H
    (cos alpha, -sin alpha)`` to rounding for any ``pitch_deg``, ``roll_deg`` and
    ``vertical_field_G``; those three are kept to follow the thesis's description,
    not because they change the result.

    With ``turn="orbit"`` (the literal reading of §5.1, which the book tests and
    rejects) the targets are thesis eq. 2.1 along the orbit, u = 1, 2, ... deg
    (``n_headings`` samples over one orbit, thesis constants, gauss), projected once
    by eq. 2.2 with ``pitch_deg`` and ``roll_deg`` as if the orbit frame were the
    vehicle's; the true heading is that of the projection, and the noise's standard
    deviation is ``noise_fraction`` times the RMS of the projected field's magnitude.
    ``horizontal_field_G`` and ``vertical_field_G`` are then unused.
    """
    if not isinstance(params, TrialParameters):
        raise TypeError(
            f"params must be TrialParameters; got {type(params).__name__}"
        )
    if len(params) != 1:
        raise ValueError(
            f"params must hold one trial; got {len(params)} (use params.trial(k))"
        )
    check_rng(rng)
    as_count(n_headings, "n_headings", minimum=4)
    f = as_scalar(noise_fraction, "noise_fraction")
    if f < 0:
        raise ValueError(f"noise_fraction must be >= 0; got {f}")
    check_choice(noise_model, "noise_model", NOISE_MODELS)
    h = as_scalar(horizontal_field_G, "horizontal_field_G", positive=True)
    zv = as_scalar(vertical_field_G, "vertical_field_G")
    theta, phi = (
        np.radians(as_scalar(pitch_deg, "pitch_deg")),
        np.radians(as_scalar(roll_deg, "roll_deg")),
    )

    check_choice(turn, "turn", ("vehicle", "orbit"))

    step = np.arange(n_headings) * (360.0 / n_headings)
    if turn == "orbit":
        mxh, myh = heading.tilt_compensate(
            fieldmodel.dipole_field(1.0 + step), np.degrees(phi), np.degrees(theta)
        )
        alpha = heading.heading_deg(mxh, myh)
        h = float(np.sqrt(np.mean(mxh**2 + myh**2)))
    else:
        alpha, a = step, np.radians(step)
        level = np.stack(  # the yawed frame
            [h * np.cos(a), -h * np.sin(a), np.full_like(a, zv)], axis=-1
        )
        tilt = rotation(1, phi) @ rotation(2, theta)  # level frame -> vehicle
        mxh, myh = heading.tilt_compensate(
            level @ tilt.T, np.degrees(phi), np.degrees(theta)
        )

    sf = (float(params.scale_x[0]), float(params.scale_y[0]))
    s = (float(params.bias_x[0]), float(params.bias_y[0]))
    n = rng.standard_normal(n_headings)
    if noise_model == "before_scale":
        x, y = heading.apply_horizontal_errors(mxh + f * h * n, myh, sf, s)
    else:
        x, y = heading.apply_horizontal_errors(mxh, myh, sf, s)
        x = x + f * h * n if noise_model == "absolute" else x * (1.0 + f * n)
    xm, ym = _rotate_heading(x, y, float(params.declination_deg[0]))
    return HeadingData(
        alpha, np.stack([mxh, myh], -1), np.stack([x, y], -1), np.stack([xm, ym], -1)
    )


@rng_keyword(1)
def train_calibration_net(
    data: HeadingData,
    *,
    rng: np.random.Generator,
    hidden: int = ANN_HIDDEN_NEURONS,
    activation: str = "linear",
    epochs: int = 200,
    learning_rate: float = 0.05,
    momentum: float = 0.9,
) -> tuple[ann.TrainingResult, MinMaxScaling, MinMaxScaling]:
    """Train a 2-``hidden``-2 network (linear output) from ``data.measured`` to ``data.target``.

    Returns the training result and the input and target scalings; the calibrated field is
    ``target_scaling.invert(ann.forward(result.net, input_scaling.apply(inputs)))``.
    """
    if not isinstance(data, HeadingData):
        raise TypeError(f"data must be HeadingData; got {type(data).__name__}")
    sx, st = MinMaxScaling.fit(data.measured), MinMaxScaling.fit(data.target)
    net = ann.init_mlp((2, hidden, 2), (activation, "linear"), rng=rng)
    result = ann.train(net, sx.apply(data.measured), st.apply(data.target), epochs=epochs, learning_rate=learning_rate, momentum=momentum)
    return result, sx, st


def heading_errors_deg(calibrated: ArrayLike, true_heading_deg: ArrayLike) -> NDArray[np.float64]:
    """Heading of calibrated components (..., n, 2) minus the true heading, wrapped to [-180, 180) deg."""
    c = as_float_array(calibrated, "calibrated")
    if c.ndim < 1 or c.shape[-1] != 2:
        raise ValueError(f"calibrated must have shape (..., 2); got {c.shape}")
    return heading.heading_error_deg(heading.heading_deg(c[..., 0], c[..., 1]), true_heading_deg)


@rng_keyword(1)
def run_trials(
    params: TrialParameters,
    *,
    rng: np.random.Generator,
    method: str = "ann",
    evaluation: str = "fresh",
    n_headings: int = 360,
    noise_fraction: float = ANN_NOISE_FRACTION_X,
    noise_model: str = "absolute",
    epochs: int = 200,
    learning_rate: float = 0.05,
    momentum: float = 0.9,
    **geometry: Any,
) -> TrialErrors:
    """Run the §5.1 experiment for every trial of ``params``: per-trial mean and RMS
    heading error.

    Parameters
    ----------
    params : TrialParameters
        One row per trial (e.g. :func:`table_5_1_parameters` or
        :func:`draw_parameters`).
    rng : numpy.random.Generator
        Draws the noise and the initial weights.
    method : {"ann", "lsq"}
        ``ann``: train the thesis's linear 2-5-2 network; ``lsq``: the closed-form
        least-squares affine map, which the trained network approaches (fitted for
        all trials at once, vectorised).
    evaluation : {"fresh", "training"}
        ``fresh``: the calibration is scored on a second turn with the same errors
        and a new noise draw; ``training``: on the turn it was fitted to.
    n_headings, noise_fraction, noise_model, **geometry
        Passed to :func:`make_heading_data`.
    epochs, learning_rate, momentum
        Passed to :func:`train_calibration_net` (``method="ann"`` only).
    """
    if not isinstance(params, TrialParameters):
        raise TypeError(
            f"params must be TrialParameters; got {type(params).__name__}"
        )
    check_choice(method, "method", ("ann", "lsq"))
    check_choice(evaluation, "evaluation", ("fresh", "training"))

    def turn(k: int) -> HeadingData:
        return make_heading_data(
            params.trial(k),
            rng=rng,
            n_headings=n_headings,
            noise_fraction=noise_fraction,
            noise_model=noise_model,
            **geometry,
        )

    fits = [turn(k) for k in range(len(params))]
    tests = [turn(k) for k in range(len(params))] if evaluation == "fresh" else fits
    alpha = fits[0].heading_deg
    x_test = np.stack([d.measured for d in tests])
    if method == "lsq":
        a, c = affine_lstsq(
            np.stack([d.measured for d in fits]), np.stack([d.target for d in fits])
        )
        err = heading_errors_deg(apply_affine(x_test, a, c), alpha)
    else:
        rows = []
        for d, xt in zip(fits, x_test):
            result, sx, st = train_calibration_net(
                d,
                rng=rng,
                epochs=epochs,
                learning_rate=learning_rate,
                momentum=momentum,
            )
            rows.append(
                heading_errors_deg(
                    st.invert(ann.forward(result.net, sx.apply(xt))), alpha
                )
            )
        err = np.stack(rows)
    return TrialErrors(err.mean(axis=-1), np.sqrt(np.mean(err**2, axis=-1)), method)


def predicted_rms_error_deg(scale_x: ArrayLike, noise_fraction: float = ANN_NOISE_FRACTION_X, noise_model: str = "absolute") -> NDArray[np.float64]:
    r"""First-order RMS heading error left by a perfect affine correction, deg.

    Noise n on the corrected x turns the heading by :math:`n\sin\alpha/H`; averaged over a full
    turn, :math:`\text{RMS} = \sigma_{\text{corr}}/(H\sqrt 2)` with
    :math:`\sigma_{\text{corr}} = fH/SF_x` (``absolute``), :math:`fH` (``before_scale``); for
    ``relative``, :math:`n = f\,H\cos\alpha\,N(0,1)` and RMS :math:`= f\,\text{rms}(\sin\alpha\cos\alpha) = f/(2\sqrt2)`.
    """
    sf = as_float_array(scale_x, "scale_x")
    if np.any(sf == 0):
        raise ValueError("scale_x must be non-zero")
    f = as_scalar(noise_fraction, "noise_fraction")
    if f < 0:
        raise ValueError(f"noise_fraction is a standard deviation and must be >= 0; got {f}")
    check_choice(noise_model, "noise_model", NOISE_MODELS)
    if noise_model == "absolute":
        rad = f / np.abs(sf) / np.sqrt(2.0)
    elif noise_model == "before_scale":
        rad = np.full(sf.shape, f / np.sqrt(2.0))
    else:
        rad = np.full(sf.shape, f / (2.0 * np.sqrt(2.0)))
    return np.degrees(rad)
