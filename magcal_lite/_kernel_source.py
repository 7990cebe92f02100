r"""The source of the compiled filter kernels' inner steps, written out for a given model.

Used by :mod:`magcal_lite._kernels_numba`; the readable NumPy filters of :mod:`magcal_lite.ekf`
and :mod:`magcal_lite.kalman` are the reference these steps reproduce.

One step of one trial (predict, or update) is straight-line code: every matrix entry is a local
variable, and a product is written out term by term, leaving out the terms that are zero by the
model's structure (the sparse Jacobian of eq. 5.1, the selection H of EKF1 and EKF2, the identity
blocks of the bias EKF, a diagonal Q or R) and the multiplications by an exact 1. The compiled
driver calls such a step inside a loop over the trials of a chunk, whose state lives in one flat
workspace: slot ``s`` of trial ``t`` is ``w[s * stride + t]``. With every offset a constant, the
compiler can prove that trials do not interact and vectorises the loop over them (several trials
per instruction). Symmetric matrices are kept as their upper triangle.

The algebra is the reference's: P- = F P F^T + Q; S = H P- H^T + R, solved by its LDL^T
factorisation for [K^T | S^-1 y] = S^-1 [H P- | y]; x = x- + K y; A = I - K H and Joseph's
P = A P- A^T + K R K^T (eq. 4.16). Results agree with the reference to rounding (tested).
"""

from __future__ import annotations

import hashlib
import json

#: The thesis's attitude Jacobian F = I + dt J of eq. 5.1 (``attitude.jacobian``): its entries
#: that are not 0 or 1, by name, and the code that computes them from the state before the step.
_F_ATTITUDE = {(0, 2): "f02", (0, 3): "f03", (0, 4): "f04", (1, 0): "f10", (1, 2): "f12", (1, 3): "f13",
               (1, 4): "f14", (2, 0): "f20", (2, 2): "f22", (2, 3): "f23", (2, 4): "f24", (2, 5): "dt",
               (3, 4): "f34", (3, 5): "f35", (4, 3): "f43", (4, 5): "f45", (5, 3): "f53", (5, 4): "f54"}
_ATTITUDE_PARAMS = ("dt", "orb", "jx", "jy", "jz", "mx", "my", "mz", "sx", "sz", "hm")
_ATTITUDE_STEP = """\
cpsi = w[{c2}]
spsi = w[{s2}]
cphi = w[{c0}]
tphi = w[{s0}] / cphi
wx = x3
wy = x4
wz = x5
across = wx * spsi + wy * cpsi
along = wx * cpsi - wy * spsi
f02 = -dt * across
f03 = dt * cpsi
f04 = -dt * spsi
f10 = dt * (across * tphi / cphi)
f12 = dt * (along / cphi)
f13 = dt * (spsi / cphi)
f14 = dt * (cpsi / cphi)
f20 = dt * (across / (cphi * cphi))
f22 = 1.0 + dt * (tphi * along)
f23 = dt * (tphi * spsi)
f24 = dt * (tphi * cpsi)
f34 = dt * ((jy - jz) * wz / jx)
f35 = dt * (((jy - jz) * wy + sx * hm) / jx)
f43 = dt * ((jz - jx) * wz / jy)
f45 = dt * ((jz - jx) * wx / jy)
f53 = dt * (((jx - jy) * wy + sz * hm) / jz)
f54 = dt * ((jx - jy) * wx / jz)
w[{x0}] = x0 + dt * along
w[{x1}] = x1 + dt * (across / cphi - orb)
w[{x2}] = x2 + dt * (tphi * across + wz)
w[{x3}] = wx + dt * (((jy - jz) * wy * wz + mx + sx * hm * wz) / jx)
w[{x4}] = wy + dt * (((jz - jx) * wx * wz + my) / jy)
w[{x5}] = wz + dt * (((jx - jy) * wx * wy + mz + sz * hm * wx) / jz)"""

#: Elementary rotations R_a(angle) of ``attitude.rotation`` as {(i, j): (sign, "c" or "s" or "1")}.
_ROTATION = {1: {(0, 0): (1, "1"), (1, 1): (1, "c"), (2, 2): (1, "c"), (1, 2): (1, "s"), (2, 1): (-1, "s")},
             2: {(1, 1): (1, "1"), (2, 2): (1, "c"), (0, 0): (1, "c"), (2, 0): (1, "s"), (0, 2): (-1, "s")},
             3: {(2, 2): (1, "1"), (0, 0): (1, "c"), (1, 1): (1, "c"), (0, 1): (1, "s"), (1, 0): (-1, "s")}}


def tri(i: int, j: int, n: int) -> int:
    """Index of entry (i, j) of a symmetric n x n matrix in its packed upper triangle."""
    i, j = min(i, j), max(i, j)
    return i * n - i * (i - 1) // 2 + (j - i)


class Layout:
    """The workspace slots of one model: ``slot[name]`` is the first slot of each block; a slot
    holds ``stride`` values, one per trial of a chunk."""

    def __init__(self, n: int, m: int, stride: int, *, prior: bool = False, nees: bool = False) -> None:
        sizes = {"x": n, "P": n * (n + 1) // 2, "trig": 6, "z": m, "skip": 1, "y": m, "nis": 1,
                 "S": m * (m + 1) // 2, "bu": n, "scratch": 1}
        if prior:
            sizes.update(xp=n, Pp=n * (n + 1) // 2)
        if nees:
            sizes.update(truth=n, nees=1)
        self.n, self.m, self.stride, self.slot, total = n, m, stride, {}, 0
        for name, size in sizes.items():
            self.slot[name] = total
            total += size
        self.size = total

    def at(self, name: str, k: int = 0) -> str:
        """The workspace index of element k of block ``name`` for trial t, as code."""
        return f"{(self.slot[name] + k) * self.stride} + t"


class _Writer:
    """Straight-line code over symbols: a symbol is (sign, factors), factors a tuple of names."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def let(self, name: str, expr: str) -> tuple[int, tuple[str, ...]]:
        self.lines.append(f"{name} = {expr}")
        return (1, (name,))

    def total(self, name: str, terms: list) -> tuple[int, tuple[str, ...]] | None:
        """Assign the sum of ``terms`` (each (sign, factors)) to ``name``; a bare symbol is reused."""
        if not terms:
            return None
        if len(terms) == 1 and len(terms[0][1]) <= 1:
            return terms[0]
        parts = []
        for sign, factors in terms:
            body = " * ".join(factors) if factors else "1.0"
            parts.append(("- " if sign < 0 else "+ ") + body)
        expr = " ".join(parts)
        return self.let(name, expr[2:] if expr.startswith("+ ") else "-" + expr[2:])


def _mul(a: tuple, b: tuple) -> tuple:
    return (a[0] * b[0], a[1] + b[1])


def render(sym: tuple) -> str:
    """A symbol as code: its sign, then its factors multiplied (1.0 for none)."""
    return ("-" if sym[0] < 0 else "") + (" * ".join(sym[1]) if sym[1] else "1.0")


def product(wr: _Writer, name: str, A: dict, B: dict, rows: int, inner: int, cols: int, *,
            upper: bool = False, plus: dict | None = None) -> dict:
    """The symbols of A B (+ plus), skipping zero entries; ``upper``: only j >= i, mirrored."""
    out = {}
    for i in range(rows):
        for j in range(i if upper else 0, cols):
            terms = [_mul(A[i, k], B[k, j]) for k in range(inner) if (i, k) in A and (k, j) in B]
            if plus is not None and (i, j) in plus:
                terms.append(plus[i, j])
            sym = wr.total(f"{name}{i}_{j}", terms)
            if sym is not None:
                out[i, j] = sym
                if upper:
                    out[j, i] = sym
    return out


def _neg(a: tuple) -> tuple:
    return (-a[0], a[1])


def transpose(A: dict) -> dict:
    return {(j, i): v for (i, j), v in A.items()}


def ldl_solve(wr: _Writer, S: dict, B: dict, m: int, cols: int, tag: str = "") -> dict:
    """Symbols of S^-1 B by S = L D L^T (S symmetric positive definite, m x m; B m x cols)."""
    L, u = {}, {}
    for j in range(m):
        for k in range(j):
            if (j, k) in L:
                u[j, k] = wr.let(f"u{tag}{j}_{k}", f"{render(L[j, k])} * d{tag}{k}")
        terms = ([S[j, j]] if (j, j) in S else []) + [_neg(_mul(L[j, k], u[j, k])) for k in range(j) if (j, k) in u]
        wr.let(f"d{tag}{j}", render(wr.total(f"dd{tag}{j}", terms) or (1, ("0.0",))))
        wr.let(f"di{tag}{j}", f"1.0 / d{tag}{j}")
        for i in range(j + 1, m):
            terms = ([S[i, j]] if (i, j) in S else []) + [
                _neg(_mul(L[i, k], u[j, k])) for k in range(j) if (i, k) in L and (j, k) in u]
            v = wr.total(f"v{tag}{i}_{j}", terms)
            if v is not None:
                L[i, j] = wr.let(f"l{tag}{i}_{j}", f"{render(v)} * di{tag}{j}")
    X = {}
    for c in range(cols):
        z = {}
        for i in range(m):
            terms = ([B[i, c]] if (i, c) in B else []) + [
                _neg(_mul(L[i, k], z[k])) for k in range(i) if (i, k) in L and k in z]
            sym = wr.total(f"z{tag}{i}_{c}", terms)
            if sym is not None:
                z[i] = sym
        for i in reversed(range(m)):
            terms = ([_mul(z[i], (1, (f"di{tag}{i}",)))] if i in z else []) + [
                _neg(_mul(L[k, i], X[k, c])) for k in range(i + 1, m) if (k, i) in L and (k, c) in X]
            sym = wr.total(f"s{tag}{i}_{c}", terms)
            if sym is not None:
                X[i, c] = sym
    return X


def _load_symmetric(wr: _Writer, lay: Layout, block: str, n: int, name: str) -> dict:
    out = {}
    for i in range(n):
        for j in range(i, n):
            out[i, j] = out[j, i] = wr.let(f"{name}{i}_{j}", f"w[{lay.at(block, tri(i, j, n))}]")
    return out


def _store_symmetric(wr: _Writer, lay: Layout, block: str, A: dict, n: int) -> None:
    for i in range(n):
        for j in range(i, n):
            wr.lines.append(f"w[{lay.at(block, tri(i, j, n))}] = {render(A[i, j]) if (i, j) in A else '0.0'}")


def _parameters(names: list[str], wr: _Writer) -> None:
    wr.lines[:0] = [f"{name} = prm[{k}]" for k, name in enumerate(names)]


def _noise(prefix: str, n: int, diagonal: bool, names: list[str]) -> dict:
    out = {}
    for i in range(n):
        for j in range(i, i + 1 if diagonal else n):
            names.append(f"{prefix}{i}_{j}")
            out[i, j] = out[j, i] = (1, (f"{prefix}{i}_{j}",))
    return out


def _function(name: str, args: str, wr: _Writer) -> str:
    return f"def {name}({args}):\n" + "".join(f"    {line}\n" for line in wr.lines)


class StepSource:
    """The predict and update steps of one filter model, as Python source for numba.

    Parameters
    ----------
    model : {"attitude", "bias", "linear"}
        Eq. 5.1 with a selection H (EKF1, EKF2); eq. 5.1 with the magnetometer bias in the state
        (``ekf.BiasEKFModel``); or a linear filter whose F and H have the given zero pattern.
    n, m : int
        States and measurements.
    measured : tuple of int
        The states measured directly (rows of H that select one state).
    q_diagonal, r_diagonal : bool
        Whether Q and R are diagonal (their other entries are then left out).
    dcm_form : tuple of (axis, angle index), optional
        The bias model's direction cosine matrix (``attitude.DCM_FORMS``).
    pattern : tuple of str, optional
        The linear model's F and H, entry by entry: "0", "1" or "x" (any other value).
    nees : bool
        Also write the NEES step (for a run with the truth).
    stride : int
        The workspace's values per slot (the driver's chunk of trials, padded).
    """

    def __init__(self, model: str, n: int, m: int, measured: tuple[int, ...], *, q_diagonal: bool,
                 r_diagonal: bool, dcm_form: tuple = (), pattern: tuple[str, str] = ("", ""),
                 nees: bool = False, stride: int) -> None:
        self.model, self.n, self.m, self.measured = model, n, m, tuple(measured)
        self.q_diagonal, self.r_diagonal, self.dcm_form, self.pattern = q_diagonal, r_diagonal, tuple(dcm_form), pattern
        self.nees = nees
        self.layout = Layout(n, m, stride, prior=model == "linear", nees=nees)
        self.params: list[str] = list(_ATTITUDE_PARAMS) if model != "linear" else []
        self.Q = _noise("q", n, q_diagonal, self.params)
        self.R = _noise("r", m, r_diagonal, self.params)
        if model == "linear":
            self.F = self._pattern_matrix("F", pattern[0], n, n)
            self.H = self._pattern_matrix("H", pattern[1], m, n)
        else:
            self.F = {(i, i): (1, ()) for i in range(n)}
            self.F.update({ij: (1, (name,)) for ij, name in _F_ATTITUDE.items()})
            self.F[2, 2] = (1, ("f22",))
        #: The steps' source, by function: ``predict``, ``update``, ``nees``, ``parameters``.
        self.parts = {"predict": self._predict(), "update": self._update(), "nees": self._nees(),
                      "parameters": self._tuple()}
        self.source = "\n".join(self.parts.values())
        spec = json.dumps([model, n, m, self.measured, q_diagonal, r_diagonal, self.dcm_form, pattern, nees, stride])
        #: What the compiled driver is specialised on: the model and a digest of its source, so
        #: that a change of this generator also changes the key of numba's cache.
        self.key = spec + "#" + hashlib.sha1(self.source.encode()).hexdigest()[:16]

    @classmethod
    def from_key(cls, key: str) -> StepSource:
        """The source of a key made by this class (for the compiler, at compile time)."""
        model, n, m, measured, qd, rd, form, pattern, nees, stride = json.loads(key.split("#")[0])
        out = cls(model, n, m, tuple(measured), q_diagonal=qd, r_diagonal=rd,
                  dcm_form=tuple(tuple(f) for f in form), pattern=tuple(pattern), nees=nees, stride=stride)
        if out.key != key:
            raise ValueError("the kernel's key does not match its source")
        return out

    def functions(self) -> dict:
        """The steps as Python functions (``predict``, ``update``, ``nees``), for numba to compile."""
        namespace: dict = {}
        exec(compile(self.source, f"<filter kernel {self.key}>", "exec"), namespace)
        return {name: namespace[name] for name in ("predict", "update", "nees", "parameters")}

    def _pattern_matrix(self, name: str, pattern: str, rows: int, cols: int) -> dict:
        out = {}
        for k, code in enumerate(pattern):
            i, j = divmod(k, cols)
            if code == "1":
                out[i, j] = (1, ())
            elif code == "x":
                self.params.append(f"{name.lower()}{i}_{j}")
                out[i, j] = (1, (f"{name.lower()}{i}_{j}",))
        return out

    def _predict(self) -> str:
        lay, n, wr = self.layout, self.n, _Writer()
        for i in range(n):
            wr.let(f"x{i}", f"w[{lay.at('x', i)}]")
        if self.model == "linear":
            for i in range(n):
                terms = [_mul(self.F[i, k], (1, (f"x{k}",))) for k in range(n) if (i, k) in self.F]
                terms.append((1, (f"w[{lay.at('bu', i)}]",)))
                wr.lines.append(f"w[{lay.at('x', i)}] = {render(wr.total(f'xp{i}', terms))}")
        else:
            idx = {f"x{i}": lay.at("x", i) for i in range(6)}
            idx.update({f"c{a}": lay.at("trig", 2 * a) for a in range(3)})
            idx.update({f"s{a}": lay.at("trig", 2 * a + 1) for a in range(3)})
            wr.lines += _ATTITUDE_STEP.format(**idx).splitlines()
        P = _load_symmetric(wr, lay, "P", n, "p")
        T = product(wr, "t", self.F, P, n, n, n)
        P = product(wr, "pp", T, transpose(self.F), n, n, n, upper=True, plus=self.Q)
        _store_symmetric(wr, lay, "P", P, n)
        if self.model == "linear":
            for i in range(n):
                wr.lines.append(f"w[{lay.at('xp', i)}] = w[{lay.at('x', i)}]")
            _store_symmetric(wr, lay, "Pp", P, n)
        _parameters(self.params, wr)
        return _function("predict", "w, t, prm, field, key", wr)

    def _measurement(self, wr: _Writer) -> tuple[dict, list]:
        """H (symbols) and the predicted measurement h(x-) (symbols), model by model."""
        H = {(r, i): (1, ()) for r, i in enumerate(self.measured)}
        h = [(1, (f"x{i}",)) for i in self.measured]
        if self.model == "linear":
            H = self.H
            h = [wr.total(f"hx{r}", [_mul(H[r, k], (1, (f"x{k}",))) for k in range(self.n) if (r, k) in H])
                 or (1, ("0.0",)) for r in range(self.m)]
        elif self.model == "bias":
            A, dA = self._dcm(wr)
            q = len(self.measured)
            for a in range(3):
                terms = [(A[a, j][0], A[a, j][1] + (f"mf{j}",)) for j in range(3) if (a, j) in A]
                h.append(wr.total(f"hm{a}", terms + [(1, (f"x{6 + a}",))]))
                for c in range(3):
                    terms = [(dA[c][a, j][0], dA[c][a, j][1] + (f"mf{j}",)) for j in range(3) if (a, j) in dA[c]]
                    sym = wr.total(f"hj{a}_{c}", terms)
                    if sym is not None:
                        H[q + a, c] = sym
                H[q + a, 6 + a] = (1, ())
        return H, h

    def _dcm(self, wr: _Writer) -> tuple[dict, list]:
        """The DCM of ``dcm_form`` at x- and its derivatives by the three angles (symbols)."""
        def factor(axis: int, index: int, derivative: bool) -> dict:
            out = {}
            for ij, (sign, kind) in _ROTATION[axis].items():
                if not derivative:
                    out[ij] = (sign, () if kind == "1" else (f"{kind}a{index}",))
                elif kind != "1":                          # d cos = -sin, d sin = cos
                    out[ij] = (-sign if kind == "c" else sign, (f"{'s' if kind == 'c' else 'c'}a{index}",))
            return out

        lay = self.layout
        for a in range(3):
            wr.let(f"ca{a}", f"w[{lay.at('trig', 2 * a)}]")
            wr.let(f"sa{a}", f"w[{lay.at('trig', 2 * a + 1)}]")
        dA = [None] * 3
        A = None
        for k, (axis, index) in enumerate(self.dcm_form):
            A = factor(axis, index, False) if A is None else product(wr, f"a{k}_", A, factor(axis, index, False), 3, 3, 3)
        for k, (_, index) in enumerate(self.dcm_form):
            D = None
            for j, (axis, idx) in enumerate(self.dcm_form):
                f = factor(axis, idx, j == k)
                D = f if D is None else product(wr, f"da{k}{j}_", D, f, 3, 3, 3)
            dA[index] = D
        return A, dA

    def _update(self) -> str:
        lay, n, m, wr = self.layout, self.n, self.m, _Writer()
        for i in range(n):
            wr.let(f"x{i}", f"w[{lay.at('x', i)}]")
        if self.model == "bias":
            wr.lines += [f"mf{j} = field[{j}]" for j in range(3)]
        P = _load_symmetric(wr, lay, "P", n, "p")
        H, h = self._measurement(wr)
        wr.let("keep", f"1.0 - w[{lay.at('skip')}]")
        y = [wr.let(f"y{r}", f"(w[{lay.at('z', r)}] - {render(h[r])}) * keep") for r in range(m)]
        HP = product(wr, "hp", H, P, m, n, n)
        S = product(wr, "sm", HP, transpose(H), m, n, m, upper=True, plus=self.R)
        _store_symmetric(wr, lay, "S", S, m)
        rhs = dict(HP)
        rhs.update({(r, n): y[r] for r in range(m)})
        X = ldl_solve(wr, S, rhs, m, n + 1)
        K = {}
        for (r, i), sym in X.items():
            if i < n:
                K[i, r] = wr.let(f"k{i}_{r}", f"{render(sym)} * keep")
        nis = [_mul(y[r], X[r, n]) for r in range(m) if (r, n) in X]
        wr.lines.append(f"w[{lay.at('nis')}] = {render(wr.total('nis', nis)) if nis else '0.0'}")
        for r in range(m):
            wr.lines.append(f"w[{lay.at('y', r)}] = y{r}")
        for i in range(n):
            terms = [(1, (f"x{i}",))] + [_mul(K[i, r], y[r]) for r in range(m) if (i, r) in K]
            wr.lines.append(f"w[{lay.at('x', i)}] = {render(wr.total(f'xn{i}', terms))}")
        KH = product(wr, "kh", K, H, n, m, n)
        A = {}
        for i in range(n):
            for j in range(n):
                if (i, j) in KH:
                    kh = render(KH[i, j])
                    A[i, j] = wr.let(f"ia{i}_{j}", f"1.0 - {kh}" if i == j else f"-({kh})")
                elif i == j:
                    A[i, j] = (1, ())
        M = product(wr, "mm", A, P, n, n, n)
        KR = product(wr, "kr", K, self.R, n, m, m)
        KRK = product(wr, "krk", KR, transpose(K), n, m, n, upper=True)
        Pn = product(wr, "pn", M, transpose(A), n, n, n, upper=True, plus=KRK)
        _store_symmetric(wr, lay, "P", Pn, n)
        _parameters(self.params, wr)
        return _function("update", "w, t, prm, field, key", wr)

    def _tuple(self) -> str:
        """``parameters(prm, key)``: the parameter array as a tuple, so the steps hold it in registers."""
        items = "".join(f"prm[{k}], " for k in range(len(self.params)))
        return f"def parameters(prm, key):\n    return ({items})\n"

    def _nees(self) -> str:
        if not self.nees:
            return "def nees(w, t, key):\n    pass\n"
        lay, n, wr = self.layout, self.n, _Writer()
        P = _load_symmetric(wr, lay, "P", n, "p")
        e = {(i, 0): wr.let(f"e{i}", f"w[{lay.at('truth', i)}] - w[{lay.at('x', i)}]") for i in range(n)}
        X = ldl_solve(wr, P, e, n, 1, tag="n")
        terms = [_mul(e[i, 0], X[i, 0]) for i in range(n) if (i, 0) in X]
        wr.lines.append(f"w[{lay.at('nees')}] = {render(wr.total('nees', terms))}")
        return _function("nees", "w, t, key", wr)
