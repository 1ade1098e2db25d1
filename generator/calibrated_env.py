"""Gymnasium environment of the calibrated diagnosis: a car, its reset, then a test drive."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from features.vector import SCHEMA
from generator.calibration import (
    LOW_PCT,
    CalibratedCar,
    CalibratedConfig,
    FleetRanges,
    draw_test_losses,
)
from generator.env import FEATURE_BOUND, features_observation
from generator.params import ParameterError


class TyreFaultCalibratedEnv(gym.Env):
    """Which tyres are low against the car's reset? One car, K reference drives, one test.

    ## Description
    Each episode draws a car of the wide fleet (:mod:`generator.fleet`: small cars to
    vans, per-corner tolerances), its sensors and its reset state (the tyres near
    placard pressure), simulates ``reference_drives`` healthy drives of it at the
    reset (other speeds, roads and payloads) and one test drive, in which zero to
    four tyres may have lost pressure against the reset and all four may have moved
    together with temperature (:func:`generator.calibration.draw_test_losses`). The
    agent names the low tyres. A contextual bandit: one decision per episode.

    ## Observation space
    ``Box(-1e4, 1e4, ((K + 1) * F,), float32)`` with ``F`` the length of
    :data:`features.vector.SCHEMA` (98) and ``K = reference_drives``: the test
    drive's feature vector first, then the K reference drives' in drive order
    (``obs.reshape(K + 1, F)``: row 0 the test, rows 1..K the references); modes not
    found are 0 (their ``found`` mask is 0).

    ## Action space
    ``MultiBinary(4)``: 1 where the tyre (fl, fr, rl, rr) is declared low.

    ## Reward
    +1 when the declared set is exactly the set of low tyres (those at least
    :data:`~generator.calibration.LOW_PCT` % below the reset; the empty set on a
    healthy car), 0 otherwise.

    ## Episode end
    ``terminated`` after the first action; never ``truncated``.

    ## Info
    ``tyre_loss_pct`` (each tyre's loss against the reset, %), ``low`` (4 bools),
    ``vehicle_class``, ``speed_kmh``, ``payload_kg``, ``road_class`` of the test
    drive; ``step`` adds ``correct``.

    ## Arguments
    ``reference_drives`` (3), ``duration_s`` (60) and ``fs_hz`` (200): the drives;
    ``ranges``: a :class:`~generator.calibration.FleetRanges`.
    ``reset(options={"tyre_loss_pct": (0, 0, 25, 0)})`` pins the test drive's losses.

    ## Version History
    * v1: The calibrated diagnosis (``TyreFault-v1``): a car of the wide fleet with
      its reference drives; any of the 15 combinations of low tyres.
    * v0: The uncalibrated diagnosis of one faulty tyre (``TyreFault-v0``,
      :class:`~generator.env.TyreFaultEnv`).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        reference_drives: int = 3,
        duration_s: float = 60.0,
        fs_hz: float = 200.0,
        ranges: FleetRanges | None = None,
    ) -> None:
        self.config = CalibratedConfig(
            episodes=1,
            seed=0,
            reference_drives=reference_drives,
            duration_s=duration_s,
            fs_hz=fs_hz,
            ranges=ranges or FleetRanges(),
        )
        n = (reference_drives + 1) * len(SCHEMA.names)
        self.observation_space = spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, (n,), np.float32)
        self.action_space = spaces.MultiBinary(4)
        self._info_now: dict[str, Any] | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"tyre_loss_pct"})
        if unknown:
            raise ParameterError(f"cannot pin {unknown}: the pinnable field is tyre_loss_pct")
        rng, r = self.np_random, self.config.ranges
        car = CalibratedCar.draw(rng, r)
        refs = car.references(self.config, rng)
        loss = draw_test_losses(rng, r)  # drawn whether pinned or not, as in TyreFault-v0
        if "tyre_loss_pct" in options:
            loss = np.asarray(options["tyre_loss_pct"], dtype=np.float64)
            if loss.shape != (4,) or not np.all((loss > -100) & (loss < 100)):
                raise ParameterError(f"tyre_loss_pct needs 4 losses in (-100, 100) %, got {loss}")
        drive = car.test_drive(loss, rng, r)
        test = car.features(drive, self.config, rng)
        self._info_now = {
            "tyre_loss_pct": tuple(float(v) for v in loss),
            "low": tuple(bool(v >= LOW_PCT) for v in loss),
            "vehicle_class": car.vehicle_class,
            "speed_kmh": drive.speed_kmh,
            "payload_kg": drive.payload_kg,
            "road_class": drive.road_class,
        }
        obs = np.concatenate([features_observation(v) for v in (test, *refs)])
        return obs, dict(self._info_now)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._info_now is None:
            raise ParameterError("call reset() before step()")
        declared = np.asarray(action)
        if declared.shape != (4,) or not self.action_space.contains(declared.astype(np.int8)):
            raise ParameterError(f"action must be 4 zeros or ones (fl, fr, rl, rr), got {action!r}")
        info = dict(self._info_now)
        info["correct"] = bool(np.array_equal(declared.astype(bool), np.array(info["low"])))
        obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        return obs, float(info["correct"]), True, False, info

    @staticmethod
    def split_observation(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(test (F,), references (K, F))`` of an observation."""
        rows = np.asarray(obs).reshape(-1, len(SCHEMA.names))
        return rows[0], rows[1:]
