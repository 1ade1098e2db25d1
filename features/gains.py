"""Relative sensor gains from the rigid-body constraint: a self-calibration.

A rigid body has three vertical degrees of freedom (heave, pitch, roll), so its
four corner accelerations satisfy one exact constraint: the warp combination
``w . a = t_r a_fl - t_r a_fr - t_f a_rl + t_f a_rr`` is zero at every instant
(``t_f``, ``t_r`` the half tracks; :meth:`features.preprocess.BodyGeometry.warp`;
``a_fl - a_fr - a_rl + a_rr`` for equal tracks). Sensors with gains ``g_c``
measure ``y_c = g_c a_c``, so the measured covariance has its near-null
direction at ``h_c ~ w_c / g_c``: the eigenvector of the smallest eigenvalue
gives all four gains up to one common factor. That factor cancels in every
ratio, correlation, frequency and damping the features use.

Why it matters: a +-3 % gain error per channel shifts the front/rear axle-force
balance (:mod:`features.axle`) by about 0.15 dB, as much as a 10 % deflation;
with the gains estimated and divided out, the healthy scatter of the balance
over the randomised fleet falls from 0.19 to 0.12 dB, that of a car with exact
sensors.

The estimate uses the wheel band (4-40 Hz), where the road excites heave,
pitch and roll strongly, so the constraint's eigenvalue (sensor noise only)
lies far below the other three. It needs the model's assumptions: a body rigid
in that band (real bodies' first torsion and bending modes lie above about
20 Hz) and four sensors at the corners of a rectangle, in the order fl, fr,
rl, rr, with a common sign convention. When they fail (a flexible mounting, a
swapped or inverted channel, a dead sensor) the estimate is implausible and
:func:`relative_gains` returns None: the record is then used as measured.
"""

from __future__ import annotations

import numpy as np

from features.preprocess import BodyGeometry

MAX_GAIN_RATIO = 1.5
"""Largest accepted ratio of the largest to the smallest estimated gain (-)."""

MAX_NULL_RATIO = 0.05
"""Largest accepted ratio of the smallest to the second smallest eigenvalue (-): above
it the constraint does not stand out from the body's motion and cannot be trusted."""


def relative_gains(y: np.ndarray, geometry: BodyGeometry | None = None) -> np.ndarray | None:
    """Estimate the four corner sensors' gains relative to their geometric mean.

    Parameters
    ----------
    y : ndarray, shape (n, 4)
        Corner accelerations at fl, fr, rl, rr, band-limited to a band where the
        body is rigid and fully excited (the wheel band) (m/s^2).
    geometry : BodyGeometry, optional
        Where the sensors sit (the paper's car by default): the half tracks set
        the constraint.

    Returns
    -------
    ndarray, shape (4,) or None
        Gains ``g_c`` with geometric mean 1 (-), so that ``y / g`` is the
        record as sensors of equal gain would have measured it; None when the
        rigid-body constraint is not visible in ``y`` (see the module notes).
    """
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != 4 or y.shape[0] < 8:
        return None
    eigenvalues, vectors = np.linalg.eigh(np.cov(y, rowvar=False))
    if not eigenvalues[1] > 0 or eigenvalues[0] > MAX_NULL_RATIO * eigenvalues[1]:
        return None
    with np.errstate(divide="ignore"):
        gains = (geometry or BodyGeometry()).rigid_constraint() / vectors[:, 0]
    gains *= np.sign(np.sum(gains))
    if not np.all(np.isfinite(gains)) or np.any(gains <= 0):
        return None
    gains /= np.exp(np.mean(np.log(gains)))
    if np.max(gains) / np.min(gains) > MAX_GAIN_RATIO:
        return None
    return gains
