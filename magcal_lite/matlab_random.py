r"""MATLAB's default uniform random stream, reproduced: Mersenne Twister MT19937 seeded 5489.

Defined in the chapter "Neural networks and the ANN heading calibration" (its page
``book/ann_table_5_1.md``), where
it shows that the parameters of the thesis's Table 5.1 are draws of this stream.

From MATLAB 7.4 (R2007a) on, a fresh MATLAB session's ``rand`` is MT19937 with seed 5489, and
each double takes two 32-bit words: ``(a * 2**26 + b) / 2**53`` with ``a`` the first word's top
27 bits and ``b`` the second's top 26 (Matsumoto and Nishimura's ``genrand_res53``). NumPy's
legacy ``RandomState(5489).random_sample`` computes exactly that, so the stream is reproduced
bit for bit. What this module adds is MATLAB's way of *using* the stream:

- ``rand(m, n)`` fills its array column by column (Fortran order), and ``rand(n)`` is ``n x n``;
- ``randperm(n)`` of that era (before R2011a) is the order that sorts ``rand(1, n)``: it costs
  ``n`` draws, and its result is 1-based;
- the Neural Network Toolbox's ``rands(s, r)``, uniform on ``[-1, 1]``, is ``2 rand(s, r) - 1``.

``randn`` is not here: until R2008b it came from a separate generator of its own, so that
normal draws never moved this stream.

This is the one place in the package with a generator that is not a ``numpy.random.Generator``
argument: it exists to replay a fixed, seeded legacy stream, and it keeps its state in the
object, never in a global.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from magcal_lite._validation import as_count

__all__ = ["MATLAB_DEFAULT_SEED", "MatlabRandom", "matlab_uniform_stream"]

#: The seed of MATLAB's default stream, ``rng('default')`` (and a fresh session from R2007a on).
MATLAB_DEFAULT_SEED: int = 5489


def _shape(dims: tuple[object, ...]) -> tuple[int, ...]:
    """MATLAB's size arguments: none is a scalar, one ``n`` is ``n x n``, more are the sizes."""
    sizes = tuple(as_count(d, f"size[{k}]", minimum=0) for k, d in enumerate(dims))
    if len(sizes) == 1:
        return (sizes[0], sizes[0])
    return sizes


class MatlabRandom:
    """MATLAB's ``rand`` stream from a seed, with the position of the next draw.

    Parameters
    ----------
    seed : int
        The Mersenne Twister seed, 0 <= seed < 2**32; MATLAB's default is 5489.

    Examples
    --------
    A fresh MATLAB session's ``rand(3)`` (filled down the columns):

    >>> MatlabRandom().rand(3).round(4)
    array([[0.8147, 0.9134, 0.2785],
           [0.9058, 0.6324, 0.5469],
           [0.127 , 0.0975, 0.9575]])
    """

    def __init__(self, seed: int = MATLAB_DEFAULT_SEED) -> None:
        self.seed = as_count(seed, "seed", minimum=0, maximum=2**32 - 1)
        self._stream = np.random.RandomState(self.seed)
        self._position = 0

    @property
    def position(self) -> int:
        """How many doubles have been drawn so far (the index of the next one)."""
        return self._position

    def _draw(self, count: int) -> NDArray[np.float64]:
        self._position += count
        return self._stream.random_sample(count)

    def skip(self, count: int) -> None:
        """Advance the stream by ``count`` draws without returning them."""
        self._draw(as_count(count, "count", minimum=0))

    def rand(self, *size: int) -> float | NDArray[np.float64]:
        """MATLAB's ``rand(...)``: uniform on (0, 1), arrays filled in column-major order.

        ``rand()`` is one float; ``rand(n)`` is ``n x n``; ``rand(m, n, ...)`` has that shape.
        """
        if not size:
            return float(self._draw(1)[0])
        shape = _shape(size)
        return self._draw(int(np.prod(shape))).reshape(shape, order="F")

    def rands(self, rows: int, cols: int) -> NDArray[np.float64]:
        """The Neural Network Toolbox's ``rands(rows, cols)``: ``2 rand(rows, cols) - 1``."""
        return 2.0 * self.rand(rows, cols) - 1.0

    def randperm(self, n: int) -> NDArray[np.int64]:
        """``randperm(n)`` as MATLAB computed it before R2011a: the 1-based order of ``rand(1, n)``.

        It costs ``n`` draws, which is how the toolbox's ``dividerand`` spends the stream.
        """
        n = as_count(n, "n", minimum=0)
        return np.argsort(self._draw(n), kind="stable") + 1


def matlab_uniform_stream(n_draws: int, *, start: int = 0, seed: int = MATLAB_DEFAULT_SEED) -> NDArray[np.float64]:
    """Draws ``start`` to ``start + n_draws - 1`` of MATLAB's ``rand`` stream from ``seed``, as a vector."""
    source = MatlabRandom(seed)
    source.skip(as_count(start, "start", minimum=0))
    return source._draw(as_count(n_draws, "n_draws", minimum=0))
