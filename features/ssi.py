"""Stochastic Subspace Identification: covariance-driven and data-driven.

Both methods identify the stochastic state-space model::

    x[k+1] = A x[k] + w[k],    y[k] = C x[k] + v[k],

of ``l`` output channels sampled at ``fs_hz``, for a whole range of model
orders from **one** singular value decomposition: the order-``n`` model uses the
``n`` leading singular triplets. The shift-invariance least squares for ``A``
reuses one QR factorisation of the largest observability matrix, because the QR
factors of its first ``n`` columns are the leading ``n`` columns and the leading
``n x n`` block of the full factors, and one inverse of the triangular factor,
whose leading ``n x n`` block is the inverse of the factor's leading block.

* :func:`ssi_cov` (SSI-cov, Peeters & De Roeck 1999): output correlations
  ``R_k = E[y[k] y[0]^T] = C A^(k-1) G`` for ``k >= 1``, block Toeplitz matrix
  ``T = O_i C_i``, SVD, ``C`` from the first block row of ``O_i``, ``A`` from its
  shift structure and ``G = E[x[k+1] y[k]^T]`` from the last block column of
  ``C_i``. Unweighted by default; with ``weighting="cva"`` (canonical variate
  analysis) the SVD is of ``L^-1 T L^-T``, where ``L L^T`` is the covariance of
  ``i`` consecutive outputs (the same for the past and the future block), and
  ``O_i = L U S^1/2``: the singular values are then the canonical correlations
  of past and future, and every direction of the output space counts by how
  predictable it is, not by how much power it carries.
* :func:`ssi_data` (SSI-data, Van Overschee & De Moor 1996, unweighted): block
  Hankel matrix of the outputs, LQ factorisation (QR of its transpose), the
  orthogonal projection of the future outputs on the past ones, SVD, Kalman
  filter state sequences ``X_i`` and ``X_{i+1}`` and a least-squares fit of
  ``[X_{i+1}; Y_i] = [A; C] X_i``. All of this is computed in the coordinates of
  the orthogonal factor ``Q``, which is never formed; ``G`` is the
  cross-covariance of the next state and the output, ``X_{i+1} Y_i^T / j``.

Each model yields continuous-time poles ``lambda = ln(mu) fs_hz`` of the
discrete eigenvalues ``mu`` of ``A``, natural frequencies ``|lambda| / (2 pi)``,
damping ratios ``-Re(lambda) / |lambda|`` and complex mode shapes ``C psi`` at
the channels. ``A``, ``C``, ``G`` and the output covariance ``R_0`` are kept for
modal-energy computations: ``R_k = C A^(k-1) G`` splits into one term per
eigenvalue, and the forward innovation model (Kalman gain) follows from
``(A, C, G, R_0)`` through the Riccati equation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.linalg import cholesky, qr, solve_triangular, svd

from features.errors import IdentificationError

METHODS = ("cov", "data")
"""Names of the two SSI variants accepted by :func:`run_ssi`."""

WEIGHTINGS = ("none", "cva")
"""Weightings of SSI-cov's Toeplitz matrix: none (principal components) or CVA."""

MIN_COLUMNS_PER_ROW = 4
"""Hankel/Toeplitz columns ``j`` needed per row ``2 i l`` (-): fewer gives noisy covariances."""


@dataclass(frozen=True)
class SsiModel:
    """The state-space model of one order and its modes.

    Attributes
    ----------
    order : int
        State dimension ``n`` (-).
    A : ndarray, shape (n, n)
        Discrete-time state matrix at the sample rate of the identification (-).
    C : ndarray, shape (l, n)
        Output matrix (m/s^2 per state unit).
    G : ndarray, shape (n, l)
        Next-state/output covariance ``E[x[k+1] y[k]^T]``, so that the output
        correlations are ``R_k = C A^(k-1) G`` for ``k >= 1``.
    mu : ndarray, shape (n,)
        Eigenvalues of ``A`` (-), sorted by frequency, then by imaginary part.
    psi : ndarray, shape (n, n)
        Right eigenvectors of ``A``, column ``k`` for ``mu[k]``.
    poles : ndarray, shape (n,)
        Continuous-time poles ``lambda = ln(mu) fs`` (rad/s).
    f_hz : ndarray, shape (n,)
        Natural frequencies ``|lambda| / (2 pi)`` (Hz).
    zeta : ndarray, shape (n,)
        Damping ratios ``-Re(lambda) / |lambda|`` (-).
    """

    order: int
    A: np.ndarray
    C: np.ndarray
    G: np.ndarray
    mu: np.ndarray
    psi: np.ndarray
    poles: np.ndarray
    f_hz: np.ndarray
    zeta: np.ndarray

    @cached_property
    def shapes(self) -> np.ndarray:
        """Mode shapes ``C psi`` at the channels, shape (l, n), each column scaled so
        that its largest-modulus entry is 1 (-); computed when first asked for (a
        band identified in other coordinates only needs them at its channels,
        :func:`map_outputs`)."""
        return _shapes(self.C, self.psi)


@dataclass(frozen=True)
class SsiResult:
    """Models of all orders identified from one record (one band).

    Attributes
    ----------
    method : str
        ``"cov"`` or ``"data"``.
    fs_hz : float
        Sample rate of the identified data (Hz); ``A`` is discrete at this rate.
    block_rows : int
        Number of block rows ``i`` (-).
    lag_offset : int
        Lags skipped before the Toeplitz matrix (SSI-cov; 0 for SSI-data) (-).
    singular_values : ndarray
        All singular values of the (weighted) Toeplitz matrix (SSI-cov; the
        canonical correlations with CVA weighting) or of the projection
        (SSI-data), descending.
    r0 : ndarray, shape (l, l)
        Output covariance ``R_0 = E[y y^T]`` ((m/s^2)^2).
    models : tuple of SsiModel
        One model per requested order, ascending.
    """

    method: str
    fs_hz: float
    block_rows: int
    lag_offset: int
    singular_values: np.ndarray
    r0: np.ndarray
    models: tuple[SsiModel, ...]

    @property
    def orders(self) -> tuple[int, ...]:
        """Model orders of :attr:`models` (-)."""
        return tuple(m.order for m in self.models)


def _check_input(y: np.ndarray, rows_needed: int, max_order: int, block_rows: int) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] < 1:
        raise IdentificationError(f"expected data of shape (n_samples, n_channels), got {y.shape}")
    if not np.all(np.isfinite(y)):
        raise IdentificationError("the data contain NaN or infinite samples: clean or cut them")
    n, n_ch = y.shape
    needed = rows_needed + MIN_COLUMNS_PER_ROW * 2 * block_rows * n_ch
    if n < needed:
        raise IdentificationError(
            f"{n} samples are too few for {block_rows} block rows of {n_ch} channels "
            f"(need at least {needed}): use a longer record or fewer block rows"
        )
    _check_orders(max_order, block_rows, n_ch)
    return y


def _check_orders(max_order: int, block_rows: int, n_ch: int) -> None:
    if max_order > (block_rows - 1) * n_ch:
        raise IdentificationError(
            f"model order {max_order} exceeds (block_rows - 1) * channels = "
            f"{(block_rows - 1) * n_ch}: use more block rows or lower orders"
        )


def _default_orders(block_rows: int, n_ch: int) -> tuple[int, ...]:
    return tuple(range(2, (block_rows - 1) * n_ch + 1, 2))


def _orders_for(y: np.ndarray, block_rows: int, orders: Sequence[int] | None) -> tuple[int, ...]:
    """The requested model orders, or the default ones for ``y``'s channel count."""
    if orders is not None:
        return tuple(orders)
    n_ch = np.shape(y)[1] if np.ndim(y) == 2 else 0
    return _default_orders(block_rows, max(n_ch, 1))


def output_correlations(y: np.ndarray, max_lag: int) -> np.ndarray:
    """Output correlation matrices ``R_k = E[y[t+k] y[t]^T]`` for ``k = 0 ... max_lag``.

    Every lag is averaged over the same ``n - max_lag`` sample pairs, in one
    batched matrix product.

    Parameters
    ----------
    y : ndarray, shape (n, l)
        Zero-mean outputs.
    max_lag : int
        Largest lag (samples).

    Returns
    -------
    ndarray, shape (max_lag + 1, l, l)
        ``R[k]`` in the squared units of ``y``.
    """
    m = y.shape[0] - max_lag
    lagged = sliding_window_view(y, m, axis=0)  # (max_lag + 1, l, m): lagged[k] = y[k:k+m].T
    return (lagged @ y[:m]) / m


def biased_correlations(y: np.ndarray, max_lag: int) -> np.ndarray:
    """Output correlations ``R_k = sum_t y[t+k] y[t]^T / n`` for ``k = 0 ... max_lag``.

    Every lag sums all ``n - k`` sample pairs and divides by ``n``: the biased
    estimate, which, unlike :func:`output_correlations`, always makes a positive
    semi-definite block Toeplitz matrix (it is the correlation of the record padded
    with zeros), as the CVA weights of :func:`ssi_cov_from_correlations` need.

    Parameters
    ----------
    y : ndarray, shape (n, l)
        Zero-mean outputs.
    max_lag : int
        Largest lag (samples), below ``n``.

    Returns
    -------
    ndarray, shape (max_lag + 1, l, l)
        ``R[k]`` in the squared units of ``y``.
    """
    n = y.shape[0]
    return np.stack([y[k:].T @ y[: n - k] for k in range(max_lag + 1)]) / n


CVA_RIDGE = 1e-8
"""Floor of the CVA weights' output covariance, relative to its mean diagonal (-). A
band-limited record has next to no power near its Nyquist frequency (the decimation
FIR's stop band), and without sensor noise the covariance is singular to machine
precision there; the floor caps the weights' gain in such directions at 1e4."""


def _cva_factor(r: np.ndarray, block_rows: int) -> np.ndarray:
    """Lower Cholesky factor ``L`` of the covariance of ``i`` consecutive outputs.

    Block ``(a, b)`` of ``L L^T`` is ``R[a - b]`` (``R[-k] = R[k]^T``), the covariance
    of both the past and the future block of the Toeplitz matrix, plus
    :data:`CVA_RIDGE` times its mean diagonal on the diagonal.

    Raises
    ------
    IdentificationError
        If the outputs carry no signal.
    """
    i, n_ch = block_rows, r.shape[1]
    lag = np.subtract.outer(np.arange(i), np.arange(i))  # a - b
    blocks = r[np.abs(lag)]  # (i, i, l, l)
    blocks = np.where((lag < 0)[:, :, None, None], blocks.transpose(0, 1, 3, 2), blocks)
    cov = blocks.transpose(0, 2, 1, 3).reshape(i * n_ch, i * n_ch)
    floor = CVA_RIDGE * np.trace(cov) / cov.shape[0]
    if not floor > 0:
        raise IdentificationError("CVA weighting needs outputs that carry a signal; these are zero")
    return cholesky(cov + floor * np.eye(cov.shape[0]), lower=True, check_finite=False)


def block_toeplitz(r: np.ndarray, block_rows: int, lag_offset: int = 0) -> np.ndarray:
    """Block Toeplitz matrix of output correlations.

    Block ``(a, b)`` is ``R[k0 + i + a - b]`` for ``a, b = 0 ... i - 1``, so the
    matrix is ``O_i A^k0 C_i`` with ``O_i = [C; C A; ...; C A^(i-1)]`` and
    ``C_i = [A^(i-1) G, ..., A G, G]``.

    Parameters
    ----------
    r : ndarray, shape (>= k0 + 2 i, l, l)
        Output correlations from :func:`output_correlations`.
    block_rows : int
        ``i`` (-).
    lag_offset : int
        ``k0`` (-).

    Returns
    -------
    ndarray, shape (i l, i l)
    """
    i = block_rows
    lags = lag_offset + i + np.subtract.outer(np.arange(i), np.arange(i))
    blocks = r[lags]  # (i, i, l, l)
    n_ch = r.shape[1]
    return blocks.transpose(0, 2, 1, 3).reshape(i * n_ch, i * n_ch)


def _poles(
    a: np.ndarray, fs_hz: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    mu, psi = np.linalg.eig(a)
    mu, psi = mu.astype(complex, copy=False), psi.astype(complex, copy=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.log(mu) * fs_hz
        f_hz = np.abs(lam) / (2 * np.pi)
        order = np.lexsort((mu.imag, f_hz))
        mu, psi, lam, f_hz = mu[order], psi[:, order], lam[order], f_hz[order]
        zeta = np.where(np.isfinite(lam), -lam.real / np.abs(lam), 1.0)
    return mu, psi, lam, f_hz, zeta


def _shapes(c: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Mode shapes ``C psi``, each column scaled so that its largest-modulus entry is 1."""
    phi = c @ psi
    peak = phi[np.argmax(np.abs(phi), axis=0), np.arange(phi.shape[1])]
    return phi / np.where(peak == 0, 1.0, peak)


def _model(order: int, a: np.ndarray, c: np.ndarray, g: np.ndarray, fs_hz: float) -> SsiModel:
    return SsiModel(order, a, c, g, *_poles(a, fs_hz))


def ssi_cov(
    y: np.ndarray,
    fs_hz: float,
    block_rows: int,
    orders: Sequence[int] | None = None,
    lag_offset: int = 0,
    weighting: str = "none",
) -> SsiResult:
    """Covariance-driven SSI for a range of model orders.

    Parameters
    ----------
    y : ndarray, shape (n, l)
        Zero-mean outputs (any unit; m/s^2 here), ``l`` channels.
    fs_hz : float
        Sample rate of ``y`` (Hz).
    block_rows : int
        ``i``: the Toeplitz matrix uses lags ``k0 + 1 ... k0 + 2 i - 1``. Choose
        ``i / fs_hz`` of the order of half a period of the lowest mode or more, but
        keep ``2 i / fs_hz`` below the time in which the slowest mode's correlation
        sinks into the estimation noise (see :class:`features.preprocess.Band`).
    orders : sequence of int, optional
        Model orders, ascending, each at most ``(i - 1) l``. Default: all even orders
        from 2 to ``(i - 1) l``.
    lag_offset : int
        ``k0``, lags skipped before the Toeplitz matrix (samples), e.g. to step over
        the wheelbase delay of the road input.
    weighting : {"none", "cva"}
        Unweighted (principal components, the default) or CVA weighting (see the
        module docstring), with weights from :func:`biased_correlations` of ``y``.

    Returns
    -------
    SsiResult

    Raises
    ------
    IdentificationError
        For NaN/inf samples, too short records, orders above ``(i - 1) l``, an
        unknown weighting, or CVA weighting of outputs that are all zero.

    Examples
    --------
    One mode at 1 Hz with 5 % damping, driven by white noise and sampled at 10 Hz:

    >>> from scipy.signal import lfilter
    >>> pole = np.exp((-0.05 + 1j * np.sqrt(1 - 0.05**2)) * 2 * np.pi / 10)
    >>> noise = np.random.default_rng(0).standard_normal(6000)
    >>> y = lfilter([1], [1, -2 * pole.real, abs(pole) ** 2], noise)
    >>> model = ssi_cov(y[:, None], 10.0, block_rows=20, orders=[2]).models[0]
    >>> round(float(model.f_hz[0]), 2), round(float(model.zeta[0]), 2)
    (1.0, 0.04)
    """
    if weighting not in WEIGHTINGS:
        raise IdentificationError(f"unknown weighting {weighting!r}: use one of {WEIGHTINGS}")
    orders = _orders_for(y, block_rows, orders)
    max_lag = lag_offset + 2 * block_rows
    y = _check_input(y, max_lag, max(orders), block_rows)
    weights = biased_correlations(y, block_rows - 1) if weighting == "cva" else None
    return ssi_cov_from_correlations(
        output_correlations(y, max_lag), fs_hz, block_rows, orders, lag_offset, weights
    )


def ssi_cov_from_correlations(
    r: np.ndarray,
    fs_hz: float,
    block_rows: int,
    orders: Sequence[int],
    lag_offset: int = 0,
    cva_correlations: np.ndarray | None = None,
) -> SsiResult:
    """SSI-cov on given output correlations (see :func:`ssi_cov`).

    Parameters
    ----------
    r : ndarray, shape (>= k0 + 2 i, l, l)
        ``R[k] = E[y[t+k] y[t]^T]`` for ``k = 0, 1, ...``.
    fs_hz, block_rows, orders, lag_offset
        As for :func:`ssi_cov`.
    cva_correlations : ndarray, shape (>= i, l, l), optional
        Correlations ``R_0 ... R_(i-1)`` whose block Toeplitz matrix is positive
        semi-definite (:func:`biased_correlations`), for CVA weighting; None
        (default) for none.

    Returns
    -------
    SsiResult

    Raises
    ------
    IdentificationError
        For fewer than ``k0 + 2 i`` lags, orders above ``(i - 1) l`` or all-zero
        ``cva_correlations``.
    """
    n_ch = r.shape[1]
    if r.shape[0] < lag_offset + 2 * block_rows:
        raise IdentificationError(
            f"{r.shape[0]} correlation lags are too few for {block_rows} block rows "
            f"after {lag_offset} skipped lags (need {lag_offset + 2 * block_rows})"
        )
    _check_orders(max(orders), block_rows, n_ch)
    toeplitz = block_toeplitz(r, block_rows, lag_offset)
    if cva_correlations is None:
        u, s, vt = svd(toeplitz, lapack_driver="gesdd")
    else:
        # SVD of L^-1 T L^-T; then O_i = L U S^1/2 and C_i = S^1/2 V^T L^T, so the
        # rest of the method runs on L U and V^T L^T as on the unweighted factors.
        ell = _cva_factor(cva_correlations, block_rows)
        half = solve_triangular(ell, toeplitz, lower=True, check_finite=False)
        weighted = solve_triangular(ell, half.T, lower=True, check_finite=False).T
        u, s, vt = svd(weighted, lapack_driver="gesdd")
        u, vt = ell @ u, vt @ ell.T
    n_max = max(orders)
    q_up, r_up = qr(u[:-n_ch, :n_max], mode="economic")
    m_shift = q_up.T @ u[n_ch:, :n_max]
    r_inv = _triangular_inverse(r_up)
    models = []
    for n in orders:
        sq = np.sqrt(s[:n])
        b = r_inv[:n, :n] @ m_shift[:n, :n]  # A in the U coordinates
        a = (b / sq[:, None]) * sq[None, :]
        c = u[:n_ch, :n] * sq
        if lag_offset:
            g = _fit_g(r, a, c, lag_offset + 1, lag_offset + 2 * block_rows - 1)
        else:
            g = sq[:, None] * vt[:n, -n_ch:]
        models.append(_model(n, a, c, g, fs_hz))
    return SsiResult("cov", float(fs_hz), block_rows, lag_offset, s, r[0], tuple(models))


def _triangular_inverse(r: np.ndarray) -> np.ndarray:
    """Inverse of an upper triangular matrix; its leading blocks invert ``r``'s leading blocks."""
    return solve_triangular(r, np.eye(r.shape[0]), check_finite=False)


def _fit_g(r: np.ndarray, a: np.ndarray, c: np.ndarray, min_lag: int, max_lag: int) -> np.ndarray:
    """Least-squares ``G`` of ``R_k = C A^(k-1) G``, ``k = min_lag ... max_lag``.

    With a lag offset the Toeplitz factor holds ``A^k0 G`` instead of ``G``;
    fitting ``G`` to the correlations avoids inverting ``A^k0``, which is
    ill-conditioned when ``A`` has fast (spurious) poles. Only the lags the model
    was identified from are fitted: the skipped ones are not of its form.
    """
    blocks = [c @ np.linalg.matrix_power(a, min_lag - 1)]
    for _ in range(max_lag - min_lag):
        blocks.append(blocks[-1] @ a)
    obs = np.vstack(blocks)
    return np.linalg.lstsq(obs, r[min_lag : max_lag + 1].reshape(-1, r.shape[2]), rcond=None)[0]


def ssi_data(
    y: np.ndarray,
    fs_hz: float,
    block_rows: int,
    orders: Sequence[int] | None = None,
) -> SsiResult:
    """Data-driven SSI (unweighted principal component form) for a range of model orders.

    Parameters
    ----------
    y : ndarray, shape (n, l)
        Zero-mean outputs, ``l`` channels.
    fs_hz : float
        Sample rate of ``y`` (Hz).
    block_rows : int
        ``i``: past and future each hold ``i`` block rows, so the method uses the
        same time span ``2 i / fs_hz`` as :func:`ssi_cov`; the same rules apply.
    orders : sequence of int, optional
        Model orders, ascending, each at most ``(i - 1) l``. Default: all even orders
        from 2 to ``(i - 1) l``.

    Returns
    -------
    SsiResult
        ``G`` of each model is ``X_{i+1} Y_i^T / j`` from the Kalman state sequences.

    Raises
    ------
    IdentificationError
        For NaN/inf samples, too short records or orders above ``(i - 1) l``.
    """
    orders = _orders_for(y, block_rows, orders)
    y = _check_input(y, 2 * block_rows, max(orders), block_rows)
    i, n_ch = block_rows, y.shape[1]
    j = y.shape[0] - 2 * i + 1
    hankel = sliding_window_view(y, j, axis=0)[: 2 * i].reshape(2 * i * n_ch, j)
    r_factor = qr(hankel.T / np.sqrt(j), mode="r")[0]
    low = r_factor[: 2 * i * n_ch].T  # L of H = L Q^T, lower triangular
    p, p1 = i * n_ch, (i + 1) * n_ch
    u, s, vt = svd(low[p:, :p], lapack_driver="gesdd")  # projection Y_f / Y_p
    y_ii = low[p:p1, :p1]  # Y_i|i in Q coordinates
    n_max = max(orders)
    q_up, r_up = qr(u[:-n_ch, :n_max], mode="economic")
    next_proj = q_up.T @ low[p1:, :p1]  # Q_up^T (Y_f^- / Y_p^+)
    r_inv = _triangular_inverse(r_up)
    models = []
    for n in orders:
        sq = np.sqrt(s[:n])
        x_next = (r_inv[:n, :n] @ next_proj[:n]) / sq[:, None]
        right = vt[:n].T / sq  # pseudo-inverse of X_i = diag(sq) V_n^T (first p columns)
        a = x_next[:, :p] @ right
        c = y_ii[:, :p] @ right
        g = x_next @ y_ii.T
        models.append(_model(n, a, c, g, fs_hz))
    return SsiResult("data", float(fs_hz), block_rows, 0, s, y_ii @ y_ii.T, tuple(models))


def run_ssi(
    y: np.ndarray,
    fs_hz: float,
    method: str,
    block_rows: int,
    orders: Sequence[int] | None = None,
    lag_offset: int = 0,
) -> SsiResult:
    """Dispatch to :func:`ssi_cov` (``method="cov"``) or :func:`ssi_data` (``"data"``).

    ``lag_offset`` applies to SSI-cov only and must be 0 for SSI-data.

    Raises
    ------
    IdentificationError
        For an unknown method, a lag offset with SSI-data, or bad data.
    """
    if method == "cov":
        return ssi_cov(y, fs_hz, block_rows, orders, lag_offset)
    if method == "data":
        if lag_offset:
            raise IdentificationError("lag_offset is defined for SSI-cov only; use 0 with 'data'")
        return ssi_data(y, fs_hz, block_rows, orders)
    raise IdentificationError(f"unknown SSI method {method!r}: use one of {METHODS}")


def map_outputs(result: SsiResult, p: np.ndarray) -> SsiResult:
    """The same models seen through other outputs ``y' = P y``.

    ``C' = P C``, ``G' = G P^T`` and ``R_0' = P R_0 P^T``: the poles are unchanged,
    the correlations become ``P R_k P^T`` and the mode shapes ``P C psi``. Used to
    identify in a reduced coordinate space (e.g. wheel space) and report shapes
    and energies at the physical channels.

    Parameters
    ----------
    result : SsiResult
        Models identified on outputs ``y`` (``l`` channels).
    p : ndarray, shape (l', l)
        Output map.

    Returns
    -------
    SsiResult
    """
    models = tuple(replace(m, C=p @ m.C, G=m.G @ p.T) for m in result.models)
    return SsiResult(
        result.method,
        result.fs_hz,
        result.block_rows,
        result.lag_offset,
        result.singular_values,
        p @ result.r0 @ p.T,
        models,
    )
