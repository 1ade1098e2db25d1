"""Naming identified modes from their shapes at the four body corners.

Body modes (bounce, pitch, roll)
    The four corner displacements ``(fl, fr, rl, rr)`` decompose exactly into the
    orthonormal rigid-body patterns heave ``(1, 1, 1, 1) / 2``, pitch ``(1, 1, -1,
    -1) / 2``, roll ``(1, -1, 1, -1) / 2`` and the non-rigid warp ``(1, -1, -1, 1) /
    2``. A body-band mode's *share* of a pattern is its squared projection on it
    (the shares sum to 1). Modes and labels are paired by the Hungarian method on
    the shares, so each label goes to at most one mode; a pairing needs a share of
    at least :data:`MIN_BODY_SHARE`. A mode that holds two patterns in similar
    shares (the paper's roll coupled with pitch) keeps the larger one as label and
    reports its share as ``purity``.

Wheel-hop modes (wheel_fl ... wheel_rr)
    Far above the body modes the body's response is mass-controlled: a wheel
    hopping at corner ``i`` pushes the body through its suspension, and the corner
    accelerations follow column ``i`` of the rigid body's corner mobility ``G
    M_b^-1 G^T`` (``M_b = diag(m_s, I_pitch, I_roll)``, ``G`` the corner geometry).
    These columns are the wheel templates; a wheel-band mode takes the label of
    the template it matches best (MAC, Hungarian pairing, at least
    :data:`MIN_WHEEL_MAC`). A symmetric axle's two hop modes nearly coincide: the
    stabilization gives each wheel its own mode even when both come from the same
    poles (:data:`features.stabilization.WHEEL_SCORE_RATIO`); when SSI still finds
    only one mode for an axle and it matches both wheels' templates, both labels
    get it, marked ``merged``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from features.preprocess import BodyGeometry
from features.stabilization import rigid_body_shares, wheel_scores

__all__ = [
    "BODY_LABELS",
    "LABELS",
    "WHEEL_LABELS",
    "BodyGeometry",
    "Labelling",
    "label_modes",
]

BODY_LABELS = ("bounce", "pitch", "roll")
WHEEL_LABELS = ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")
LABELS = BODY_LABELS + WHEEL_LABELS
MIN_BODY_SHARE = 0.4
MIN_WHEEL_MAC = 0.3


@dataclass(frozen=True)
class Labelling:
    """Which identified mode carries which label.

    Attributes
    ----------
    mode_of : dict of str to int
        Index (into the list given to :func:`label_modes`) of the mode with each
        label; labels not found are absent.
    purity : dict of str to float
        Share of the label's body pattern, or MAC with the wheel template (-).
    merged : frozenset of str
        Wheel labels that share one mode with their axle partner.
    """

    mode_of: dict[str, int]
    purity: dict[str, float]
    merged: frozenset[str]


def _pair(score: np.ndarray, minimum: float) -> list[tuple[int, int, float]]:
    if score.size == 0:
        return []
    rows, cols = linear_sum_assignment(-score)
    return [
        (r, c, float(score[r, c]))
        for r, c in zip(rows, cols, strict=True)
        if score[r, c] >= minimum
    ]


def label_modes(
    shapes: list[np.ndarray], bands: list[str], geometry: BodyGeometry | None = None
) -> Labelling:
    """Label identified modes from their corner shapes.

    Parameters
    ----------
    shapes : list of ndarray, shape (4,)
        Complex or real mode shapes at fl, fr, rl, rr.
    bands : list of str
        Band of each mode: ``"body"`` modes may be bounce/pitch/roll, ``"wheel"``
        modes wheel_fl ... wheel_rr; other bands are not labelled.
    geometry : BodyGeometry, optional
        Sets the wheel templates (the paper's car by default).

    Returns
    -------
    Labelling
    """
    geometry = geometry or BodyGeometry()
    mode_of: dict[str, int] = {}
    purity: dict[str, float] = {}
    body = [k for k, band in enumerate(bands) if band == "body"]
    if body:
        shares = rigid_body_shares(np.array([shapes[k] for k in body]))[:, :3]
        for r, c, s in _pair(shares, MIN_BODY_SHARE):
            mode_of[BODY_LABELS[c]], purity[BODY_LABELS[c]] = body[r], s
    wheel = [k for k, band in enumerate(bands) if band == "wheel"]
    merged: set[str] = set()
    if wheel:
        score = wheel_scores(np.array([shapes[k] for k in wheel]), geometry)
        for r, c, s in _pair(np.atleast_2d(score), MIN_WHEEL_MAC):
            mode_of[WHEEL_LABELS[c]], purity[WHEEL_LABELS[c]] = wheel[r], s
        for c, label in enumerate(WHEEL_LABELS):
            partner = WHEEL_LABELS[c ^ 1]
            if label in mode_of or partner not in mode_of:
                continue
            r = wheel.index(mode_of[partner])
            if score[r, c] >= MIN_WHEEL_MAC:
                mode_of[label], purity[label] = mode_of[partner], float(score[r, c])
                merged |= {label, partner}
    return Labelling(mode_of=mode_of, purity=purity, merged=frozenset(merged))
