"""Wheel labels of one mode per axle: the merged partner, and no merge without it."""

import numpy as np
import pytest

from features.labels import label_modes
from features.preprocess import BodyGeometry

FL, FR, RL, RR = BodyGeometry().wheel_templates()


def test_one_in_phase_front_hop_carries_both_front_labels():
    # Both front wheels hopping in phase, the left a little harder, push the body
    # with FL + 0.8 FR; in wheel space (1.8, 1.8, 0.2), whose MAC with the front
    # vertices (1, 1, +-1) is 3.8^2 / 19.56 and 3.4^2 / 19.56, with the rear ones
    # 0.2^2 / 19.56. Found once, it is both front wheels' mode, each with its MAC.
    labels = label_modes([FL + 0.8 * FR, RR], ["wheel", "wheel"])
    assert labels.mode_of == {"wheel_fl": 0, "wheel_fr": 0, "wheel_rr": 1}
    assert labels.merged == {"wheel_fl", "wheel_fr"}
    assert labels.purity["wheel_fl"] == pytest.approx(3.8**2 / 19.56, rel=1e-9)
    assert labels.purity["wheel_fr"] == pytest.approx(3.4**2 / 19.56, rel=1e-9)
    assert labels.purity["wheel_rr"] == pytest.approx(1.0, rel=1e-9)


def test_a_single_wheels_hop_is_not_given_to_its_partner():
    # The front-left template alone has MAC 1/9 with the front-right one, below
    # MIN_WHEEL_MAC: the partner's label stays absent rather than borrowed.
    labels = label_modes([FL, RL - RR], ["wheel", "wheel"])
    assert labels.mode_of["wheel_fl"] == 0
    assert "wheel_fr" not in labels.mode_of
    assert {labels.mode_of["wheel_rl"], labels.mode_of["wheel_rr"]} == {1}
    assert labels.merged == {"wheel_rl", "wheel_rr"}
    np.testing.assert_allclose(labels.purity["wheel_rr"], 1 / 3, rtol=1e-9)
