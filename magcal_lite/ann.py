r"""Neural networks: activations, a NumPy multilayer perceptron with hand-written backpropagation,
batch gradient-descent training, a gradient check, and the same network in PyTorch.

Defined in the chapter "Neural networks and the ANN heading calibration" (``book/ann.md``),
after thesis ch. 3 (eqs. 3.1-3.28).

Conventions follow the thesis's layers i -> j -> k: a layer maps the outputs Phi of the layer
before it through the net input ``I = Phi @ W + b`` (``W[p, q]`` is the thesis's ``w_pq``) and the
activation ``Phi' = f(I)``. The loss is the thesis's squared error epsilon^2 = sum_q (T_q -
Phi_q)^2, averaged over the samples of a batch (no factor 1/2, so the 2 of eq. 3.9 stays).

The torch twin (:func:`to_torch`, :func:`train_torch`) is defined in :mod:`magcal_lite.ann_torch`, which
imports ``torch`` only inside its functions, so ``import magcal_lite.ann`` is fast.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from magcal_lite._validation import as_count, as_float_array, as_scalar, check_choice, check_rng, rng_keyword

__all__ = [
    "ACTIVATIONS",
    "Activation",
    "MLP",
    "Gradients",
    "TrainingResult",
    "GradientCheck",
    "init_mlp",
    "forward",
    "loss",
    "backward",
    "train",
    "gradient_check",
    "to_torch",
    "train_torch",
]

#: The activations of thesis §3.1 (Figs 3.3-3.6).
ACTIVATIONS: tuple[str, ...] = ("threshold", "linear", "sigmoid", "tanh")


@dataclass(frozen=True)
class Activation:
    r"""An activation function f and its derivative f', thesis §3.1 (Figs 3.3-3.6).

    ``threshold``: f = 1 if n >= 0 else 0 (f' = 0 wherever it exists);
    ``linear``: f = alpha n, f' = alpha;
    ``sigmoid``: f = 1 / (1 + e^{-alpha n}), f' = alpha f (1 - f);
    ``tanh``: f = tanh(alpha n), f' = alpha (1 - f^2).

    Parameters
    ----------
    name : str
        One of :data:`ACTIVATIONS`.
    alpha : float
        Slope parameter alpha, positive (dimensionless).
    """

    name: str = "linear"
    alpha: float = 1.0

    def __post_init__(self) -> None:
        check_choice(self.name, "activation", ACTIVATIONS)
        object.__setattr__(
            self, "alpha", as_scalar(self.alpha, "alpha", positive=True)
        )

    def __call__(self, n: ArrayLike) -> NDArray[np.float64]:
        """f(n), elementwise."""
        n = np.asarray(n, dtype=float)
        a = self.alpha
        if self.name == "threshold":
            return (n >= 0).astype(float)
        if self.name == "linear":
            return a * n
        if self.name == "sigmoid":
            # = 1/(1+e^{-an}), without overflow
            return 0.5 * (1.0 + np.tanh(0.5 * a * n))
        return np.tanh(a * n)

    def derivative(self, n: ArrayLike) -> NDArray[np.float64]:
        """f'(n), elementwise, from the closed forms of the thesis (in terms of f
        itself)."""
        n = np.asarray(n, dtype=float)
        a = self.alpha
        if self.name == "threshold":
            return np.zeros_like(n)
        if self.name == "linear":
            return np.full_like(n, a)
        f = self(n)
        if self.name == "sigmoid":
            return a * f * (1.0 - f)
        return a * (1.0 - f**2)


def _activation(value: Activation | str) -> Activation:
    if isinstance(value, Activation):
        return value
    if isinstance(value, str):
        return Activation(value)
    raise TypeError(f"activation must be an Activation or one of {ACTIVATIONS}; got {type(value).__name__}")


@dataclass(frozen=True)
class MLP:
    """A fully connected feedforward network: weights, biases and one activation per layer.

    Attributes
    ----------
    weights : tuple of numpy.ndarray
        ``weights[l]`` has shape ``(n_in, n_out)`` of layer ``l``; element ``[p, q]`` is w_pq.
    biases : tuple of numpy.ndarray
        ``biases[l]`` has shape ``(n_out,)``.
    activations : tuple of Activation
        One per layer.
    """

    weights: tuple[NDArray[np.float64], ...]
    biases: tuple[NDArray[np.float64], ...]
    activations: tuple[Activation, ...]

    def __post_init__(self) -> None:
        ws = tuple(as_float_array(w, f"weights[{i}]") for i, w in enumerate(self.weights))
        bs = tuple(as_float_array(b, f"biases[{i}]") for i, b in enumerate(self.biases))
        acts = tuple(_activation(a) for a in self.activations)
        if not ws:
            raise ValueError("an MLP needs at least one layer")
        if not (len(ws) == len(bs) == len(acts)):
            raise ValueError(f"got {len(ws)} weight matrices, {len(bs)} bias vectors, {len(acts)} activations; need one each per layer")
        for i, (w, b) in enumerate(zip(ws, bs)):
            if w.ndim != 2:
                raise ValueError(f"weights[{i}] must be 2-D (n_in, n_out); got shape {w.shape}")
            if b.shape != (w.shape[1],):
                raise ValueError(f"biases[{i}] must have shape ({w.shape[1]},); got {b.shape}")
            if i and w.shape[0] != ws[i - 1].shape[1]:
                raise ValueError(f"weights[{i}] takes {w.shape[0]} inputs but layer {i - 1} gives {ws[i - 1].shape[1]}")
        object.__setattr__(self, "weights", ws)
        object.__setattr__(self, "biases", bs)
        object.__setattr__(self, "activations", acts)

    @property
    def sizes(self) -> tuple[int, ...]:
        """Layer sizes, inputs first, e.g. (2, 5, 2)."""
        return (self.weights[0].shape[0],) + tuple(w.shape[1] for w in self.weights)

    @property
    def n_parameters(self) -> int:
        """Number of weights and biases."""
        return int(sum(w.size + b.size for w, b in zip(self.weights, self.biases)))


@dataclass(frozen=True)
class Gradients:
    """Derivatives of the loss with respect to each layer's weights and biases (shapes as in MLP)."""

    weights: tuple[NDArray[np.float64], ...]
    biases: tuple[NDArray[np.float64], ...]

    def flat(self) -> NDArray[np.float64]:
        """All derivatives in one vector, layer by layer (weights then bias)."""
        return np.concatenate([np.concatenate([w.ravel(), b]) for w, b in zip(self.weights, self.biases)])


@dataclass(frozen=True)
class TrainingResult:
    """A trained network and its loss before each epoch's update (``losses[0]`` is the initial loss).

    ``validation_losses`` holds the loss on the validation data at the same epochs, or is None.
    """

    net: MLP
    losses: NDArray[np.float64] = field(repr=False)
    learning_rate: float
    momentum: float
    validation_losses: NDArray[np.float64] | None = field(default=None, repr=False)

    @property
    def final_loss(self) -> float:
        """The loss of the returned network."""
        return float(self.losses[-1])


@dataclass(frozen=True)
class GradientCheck:
    """Backprop gradient against central finite differences: the largest relative error."""

    max_relative_error: float
    analytic: NDArray[np.float64] = field(repr=False)
    numeric: NDArray[np.float64] = field(repr=False)


@rng_keyword(2)
def init_mlp(
    sizes: Sequence[int],
    activations: Sequence[Activation | str] | Activation | str,
    scale: float = 0.5,
    *,
    rng: np.random.Generator,
) -> MLP:
    """Small random initial weights (thesis §3.2 training step 1), seeded through
    ``rng``.

    Weights are uniform in ``[-scale, scale] / sqrt(n_in)``; biases start at zero.

    Parameters
    ----------
    sizes : sequence of int
        Layer sizes, inputs first: ``(2, 5, 2)`` is the thesis's network.
    activations : Activation, str, or a sequence of them
        One per layer, or one for all.
    rng : numpy.random.Generator
    scale : float
        Half-width of the uniform draw, times ``1/sqrt(n_in)``.
    """
    check_rng(rng)
    sizes = tuple(sizes)
    if len(sizes) < 2 or not all(
        isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s > 0
        for s in sizes
    ):
        raise ValueError(
            "sizes must be two or more positive integers (inputs first); got "
            f"{sizes}"
        )
    scale = as_scalar(scale, "scale", positive=True)
    n_layers = len(sizes) - 1
    if isinstance(activations, (str, Activation)):
        acts = (activations,) * n_layers
    else:
        acts = tuple(activations)
        if len(acts) != n_layers:
            raise ValueError(
                f"need {n_layers} activations for sizes {sizes}; got {len(acts)}"
            )
    ws = tuple(
        rng.uniform(-scale, scale, (m, n)) / np.sqrt(m)
        for m, n in zip(sizes[:-1], sizes[1:])
    )
    bs = tuple(np.zeros(n) for n in sizes[1:])
    return MLP(ws, bs, acts)


def _training_settings(epochs: object, learning_rate: object, momentum: object) -> tuple[int, float, float]:
    """Checked (epochs, learning rate eta, momentum mu) for the training loops."""
    n = as_count(epochs, "epochs")
    eta = as_scalar(learning_rate, "learning_rate", positive=True)
    mu = as_scalar(momentum, "momentum")
    if not 0.0 <= mu < 1.0:
        raise ValueError(f"momentum must be in [0, 1); got {mu}")
    return n, eta, mu


def _check_net(net: Any) -> MLP:
    if not isinstance(net, MLP):
        raise TypeError(f"net must be a magcal_lite.ann.MLP; got {type(net).__name__}")
    return net


def _inputs(net: MLP, x: ArrayLike) -> NDArray[np.float64]:
    x = as_float_array(x, "x")
    if x.ndim != 2 or x.shape[1] != net.sizes[0]:
        raise ValueError(f"x must have shape (n_samples, {net.sizes[0]}); got {x.shape}")
    return x


def _targets(net: MLP, x: NDArray[np.float64], t: ArrayLike) -> NDArray[np.float64]:
    t = as_float_array(t, "targets")
    if t.shape != (x.shape[0], net.sizes[-1]):
        raise ValueError(f"targets must have shape ({x.shape[0]}, {net.sizes[-1]}) to match x; got {t.shape}")
    return t


def _forward_raw(ws: Sequence[NDArray[np.float64]], bs: Sequence[NDArray[np.float64]], acts: Sequence[Activation], x: NDArray[np.float64]) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Net inputs I and outputs Phi of every layer (``phis[0]`` is x); no input checks."""
    phis, nets = [x], []
    for w, b, f in zip(ws, bs, acts):
        i_net = phis[-1] @ w + b
        nets.append(i_net)
        phis.append(f(i_net))
    return nets, phis


def _backward_raw(
    ws: Sequence[NDArray[np.float64]],
    bs: Sequence[NDArray[np.float64]],
    acts: Sequence[Activation],
    x: NDArray[np.float64],
    t: NDArray[np.float64],
) -> tuple[float, list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Loss and its gradient (weights, biases) by backpropagation; no input
    checks."""
    nets, phis = _forward_raw(ws, bs, acts, x)
    err = t - phis[-1]
    value = float(np.mean(np.sum(err**2, axis=1)))
    # eqs. 3.9-3.10, output layer
    delta = 2.0 * err * acts[-1].derivative(nets[-1]) / x.shape[0]
    gw: list[NDArray[np.float64]] = []
    gb: list[NDArray[np.float64]] = []
    for layer in range(len(ws) - 1, -1, -1):
        gw.append(-phis[layer].T @ delta)  # eqs. 3.7-3.8, 3.24-3.25
        gb.append(-delta.sum(axis=0))
        if layer:  # eqs. 3.15-3.23, hidden delta
            delta = (delta @ ws[layer].T) * acts[layer - 1].derivative(
                nets[layer - 1]
            )
    return value, gw[::-1], gb[::-1]


def forward(net: MLP, x: ArrayLike) -> NDArray[np.float64]:
    """The network's outputs for inputs ``x`` of shape ``(n_samples, n_inputs)``."""
    net = _check_net(net)
    return _forward_raw(net.weights, net.biases, net.activations, _inputs(net, x))[1][-1]


def loss(net: MLP, x: ArrayLike, targets: ArrayLike) -> float:
    """Mean over samples of the thesis's epsilon^2 = sum_q (T_q - Phi_q)^2 (eqs. 3.13-3.14)."""
    net = _check_net(net)
    x = _inputs(net, x)
    t = _targets(net, x, targets)
    return float(np.mean(np.sum((t - _forward_raw(net.weights, net.biases, net.activations, x)[1][-1]) ** 2, axis=1)))


def backward(net: MLP, x: ArrayLike, targets: ArrayLike) -> Gradients:
    r"""Gradient of :func:`loss` by backpropagation, eqs. 3.1-3.28 in matrix form.

    Output layer: :math:`\delta_k = 2 (T - \Phi_k) \odot f'(I_k) / N`; hidden layers:
    :math:`\delta_j = (\delta_k W_k^\mathsf{T}) \odot f'(I_j)`; for every layer
    :math:`\partial L/\partial W = -\Phi_{\text{in}}^\mathsf{T}\delta`,
    :math:`\partial L/\partial b = -\sum_n \delta`.
    """
    net = _check_net(net)
    x = _inputs(net, x)
    t = _targets(net, x, targets)
    _, gw, gb = _backward_raw(net.weights, net.biases, net.activations, x, t)
    return Gradients(tuple(gw), tuple(gb))


def train(
    net: MLP,
    x: ArrayLike,
    targets: ArrayLike,
    *,
    epochs: int,
    learning_rate: float,
    momentum: float = 0.0,
    validation: tuple[ArrayLike, ArrayLike] | None = None,
) -> TrainingResult:
    r"""Batch gradient descent with optional momentum (the weight updates of eqs.
    3.11-3.12 and 3.26-3.28).

    :math:`v \leftarrow \mu v - \eta\,\partial L/\partial w`, :math:`w \leftarrow w +
    v`; with ``momentum = 0`` this is the thesis's :math:`w(n+1) = w(n) +
    \eta\,\delta\,\Phi`.

    Parameters
    ----------
    net : MLP
        Initial network (not modified).
    x, targets : array_like, shapes (n_samples, n_in) and (n_samples, n_out)
    epochs : int
        Number of full-batch updates, >= 1.
    learning_rate : float
        eta > 0.
    momentum : float
        mu in [0, 1).
    validation : (x_val, targets_val), optional
        Held-out data whose loss is recorded at every epoch (never trained on).

    Raises
    ------
    ValueError
        If the loss becomes non-finite (the learning rate is too large).
    """
    net = _check_net(net)
    x = _inputs(net, x)
    t = _targets(net, x, targets)
    epochs, eta, mu = _training_settings(epochs, learning_rate, momentum)
    ws = [w.copy() for w in net.weights]
    bs = [b.copy() for b in net.biases]
    vw = [np.zeros_like(w) for w in ws]
    vb = [np.zeros_like(b) for b in bs]
    acts = net.activations
    if validation is not None:
        if not isinstance(validation, tuple) or len(validation) != 2:
            raise TypeError("validation must be a tuple (x_val, targets_val)")
        xv = _inputs(net, validation[0])
        tv = _targets(net, xv, validation[1])
        val_losses: NDArray[np.float64] | None = np.empty(int(epochs) + 1)
    else:
        val_losses = None

    def val_loss() -> float:
        return float(
            np.mean(
                np.sum((tv - _forward_raw(ws, bs, acts, xv)[1][-1]) ** 2, axis=1)
            )
        )

    losses = np.empty(int(epochs) + 1)
    # divergence is reported below instead
    with np.errstate(over="ignore", invalid="ignore"):
        for epoch in range(int(epochs)):
            if val_losses is not None:
                val_losses[epoch] = val_loss()
            losses[epoch], gw, gb = _backward_raw(ws, bs, acts, x, t)
            if not (
                np.isfinite(losses[epoch])
                and all(np.all(np.isfinite(g)) for g in gw + gb)
            ):
                raise ValueError(
                    f"the loss diverged at epoch {epoch}: reduce learning_rate (now "
                    f"{eta})"
                )
            for k in range(len(ws)):
                vw[k] = mu * vw[k] - eta * gw[k]
                vb[k] = mu * vb[k] - eta * gb[k]
                ws[k] = ws[k] + vw[k]
                bs[k] = bs[k] + vb[k]
        losses[-1] = _backward_raw(ws, bs, acts, x, t)[0]
    if not np.isfinite(losses[-1]):
        raise ValueError(f"the loss diverged: reduce learning_rate (now {eta})")
    if val_losses is not None:
        val_losses[-1] = val_loss()
    return TrainingResult(
        MLP(tuple(ws), tuple(bs), acts), losses, eta, mu, val_losses
    )


def _with_flat(net: MLP, theta: NDArray[np.float64]) -> MLP:
    ws, bs, k = [], [], 0
    for w, b in zip(net.weights, net.biases):
        ws.append(theta[k : k + w.size].reshape(w.shape))
        k += w.size
        bs.append(theta[k : k + b.size].copy())
        k += b.size
    return MLP(tuple(ws), tuple(bs), net.activations)


def gradient_check(net: MLP, x: ArrayLike, targets: ArrayLike, step: float = 1e-6) -> GradientCheck:
    """Compare :func:`backward` with central differences of :func:`loss`, parameter by parameter.

    The relative error of each component is ``|g - g_fd| / max(|g| + |g_fd|, floor)`` with
    ``floor = 1e-8 * max(1, max |g|)`` (so that components that are zero do not divide by zero);
    the result reports the largest. Central differences with ``step = 1e-6`` are accurate to
    about 1e-9 in float64.
    """
    net = _check_net(net)
    x = _inputs(net, x)
    t = _targets(net, x, targets)
    h = as_scalar(step, "step", positive=True)
    analytic = backward(net, x, t).flat()
    theta = Gradients(net.weights, net.biases).flat()
    numeric = np.empty_like(theta)
    for k in range(theta.size):
        plus, minus = theta.copy(), theta.copy()
        plus[k] += h
        minus[k] -= h
        numeric[k] = (loss(_with_flat(net, plus), x, t) - loss(_with_flat(net, minus), x, t)) / (2 * h)
    scale = np.maximum(np.abs(analytic) + np.abs(numeric), 1e-8 * max(1.0, float(np.abs(analytic).max())))
    rel = np.abs(analytic - numeric) / scale
    return GradientCheck(float(rel.max()), analytic, numeric)


# The torch twin lives in its own module (import torch only when it is used); its functions are
# part of this module's interface.
from magcal_lite.ann_torch import to_torch, train_torch
