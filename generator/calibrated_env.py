"""Gymnasium environments of the calibrated diagnosis: a car, its reset, then test drives."""

from __future__ import annotations

import dataclasses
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
    draw_drift,
    draw_test_losses,
    with_drift,
)
from generator.env import FEATURE_BOUND, features_observation
from generator.params import CORNERS, ParameterError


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
    :data:`features.vector.SCHEMA` (104) and ``K = reference_drives``: the test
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
      its reference drives; any of the 15 combinations of low tyres; each drive's
      road of its own waviness (``FleetRanges.waviness``, from 2026-12-24, before
      the issue that asks for v1 is closed).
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
        declared = self._declared(action)
        info = dict(self._info_now)
        info["correct"] = bool(np.array_equal(declared, np.array(info["low"])))
        obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        return obs, float(info["correct"]), True, False, info

    def _declared(self, action: Any) -> np.ndarray:
        """The tyres an action declares low (4 bools); a clear error for anything else."""
        declared = np.asarray(action)
        if declared.shape != (4,) or not self.action_space.contains(declared.astype(np.int8)):
            raise ParameterError(f"action must be 4 zeros or ones (fl, fr, rl, rr), got {action!r}")
        return declared.astype(bool)

    @staticmethod
    def split_observation(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(test (F,), references (K, F))`` of an observation."""
        rows = np.asarray(obs).reshape(-1, len(SCHEMA.names))
        return rows[0], rows[1:]


class TyreFaultCalibratedOnlineEnv(TyreFaultCalibratedEnv):
    """Online monitoring of a calibrated car: its reference drives, then a long drive.

    ## Description
    Each episode draws a car of the wide fleet and its reset as
    :class:`TyreFaultCalibratedEnv` does and simulates its ``reference_drives``
    healthy drives at the reset: the calibration phase, done before the first
    observation. Then the car drives ``max_windows`` consecutive windows of
    ``duration_s`` each, at one payload, speed, road class and sensor noise (a
    trip), every window on a fresh stretch of road. All four tyres carry the trip's
    drift against the reset (a common temperature shift within
    ``ranges.temperature_pct`` and each tyre's own scatter, not a fault). With
    probability ``1 - healthy_share`` one tyre starts to leak at a time uniform over
    the first ``leak_start_max`` of the drive and loses pressure linearly at
    ``leak_rate_pct_per_min`` (drawn per episode), down to at most the top of
    ``ranges.deflation_pct``. Each window is simulated at the pressures of its
    mid-point (the leak is slow against the car's second-long memory).

    ## Observation space
    As :class:`TyreFaultCalibratedEnv`, one window per step: the current window's
    feature vector, then the K reference drives' (the same in every step).

    ## Action space
    ``MultiBinary(4)``: all zeros to keep watching; any other value declares that
    set of tyres (fl, fr, rl, rr) low and ends the episode.

    ## Reward
    Declaring exactly the leaking tyre once its leak has taken ``alarm_pct`` (20 %:
    UN R141's threshold) earns ``1 - 0.5 * delay / drive length``, ``delay`` the
    time since it crossed ``alarm_pct``; declaring it before that, once its leak has
    begun, earns 1 (early detection). Any other declaration, and any declaration
    on a car without a leak: -1 (a false alarm). Waiting: 0.

    ## Episode end
    ``terminated`` on a declaration; ``truncated`` after ``max_windows`` windows.

    ## Info
    For the current window: ``tyre_loss_pct`` (each tyre's loss against the reset at
    the window's mid-point, %, the drift included) and ``low`` (4 bools, at least
    :data:`~generator.calibration.LOW_PCT` % low); ``t_s`` (time at the window's
    end); ``leak_wheel`` (the tyre that leaks in this episode, or "none"),
    ``leak_start_s`` and ``leak_rate_pct_per_min``; ``vehicle_class``,
    ``speed_kmh``, ``payload_kg``, ``road_class`` of the trip. A declaration adds
    ``correct`` (the declared set is the leaking tyre, its leak begun).

    ## Arguments
    Those of :class:`TyreFaultCalibratedEnv`, and ``max_windows`` (20: a 20-minute
    drive of 60 s windows), ``alarm_pct`` (20), ``leak_rate_pct_per_min`` range
    (1-10), ``leak_start_max`` (0.5 of the drive), ``healthy_share`` (0.3).
    ``reset(options=...)`` pins ``leak_wheel`` ("fl", "fr", "rl", "rr" or "none"),
    ``leak_start_s`` and ``leak_rate_pct_per_min``.

    ## Version History
    * v1: The calibrated online monitor (``TyreFaultOnline-v1``): a car of the wide
      fleet, its calibration phase of reference drives, then possibly a leak; each
      trip's road of its own waviness (from 2026-12-24, as ``TyreFault-v1``).
    * v0: One car family, uncalibrated (``TyreFaultOnline-v0``,
      :class:`~generator.env.TyreFaultOnlineEnv`).
    """

    PINNABLE: ClassVar[tuple[str, ...]] = ("leak_wheel", "leak_start_s", "leak_rate_pct_per_min")

    def __init__(
        self,
        reference_drives: int = 3,
        duration_s: float = 60.0,
        fs_hz: float = 200.0,
        ranges: FleetRanges | None = None,
        max_windows: int = 20,
        alarm_pct: float = 20.0,
        leak_rate_pct_per_min: tuple[float, float] = (1.0, 10.0),
        leak_start_max: float = 0.5,
        healthy_share: float = 0.3,
    ) -> None:
        super().__init__(reference_drives, duration_s, fs_hz, ranges)
        if max_windows < 1:
            raise ParameterError(f"max_windows must be at least 1, got {max_windows}")
        if not 0.0 <= healthy_share <= 1.0:
            raise ParameterError(f"healthy_share must lie in [0, 1], got {healthy_share}")
        self.max_windows = int(max_windows)
        self.alarm_pct = float(alarm_pct)
        self.leak_rate_range = tuple(float(v) for v in leak_rate_pct_per_min)
        self.leak_start_max = float(leak_start_max)
        self.healthy_share = float(healthy_share)
        self._episode: dict[str, Any] | None = None
        self._t = 0

    @property
    def drive_length_s(self) -> float:
        """Length of a whole episode's drive (s)."""
        return self.max_windows * self.config.duration_s

    def _leak_at(self, t_s: float) -> float:
        """The leaking tyre's own loss at ``t_s`` (%, before the drift; 0 before its leak)."""
        e = self._episode
        assert e is not None
        lost = e["leak_rate_pct_per_min"] * max(0.0, t_s - e["leak_start_s"]) / 60.0
        return float(min(lost, self.config.ranges.deflation_pct[1]))

    def _losses_at(self, t_s: float) -> np.ndarray:
        """Every tyre's loss against the reset at ``t_s`` (%, shape (4,))."""
        e = self._episode
        assert e is not None
        leak = np.zeros(4)
        if e["leak_wheel"] != "none":
            leak[CORNERS.index(e["leak_wheel"])] = self._leak_at(t_s)
        return with_drift(leak, e["common_pct"], e["own_pct"])

    def _observe(self) -> tuple[np.ndarray, dict[str, Any]]:
        """Simulate the current window: its observation and info (kept for ``step``)."""
        e = self._episode
        assert e is not None
        loss = self._losses_at((self._t + 0.5) * self.config.duration_s)
        drive = dataclasses.replace(e["trip"], tyre_deflation_pct=e["car"].tyres(loss))
        test = e["car"].features(drive, self.config, self.np_random)
        self._info_now = {
            "tyre_loss_pct": tuple(float(v) for v in loss),
            "low": tuple(bool(v >= LOW_PCT) for v in loss),
            "t_s": (self._t + 1) * self.config.duration_s,
            **{k: e[k] for k in self.PINNABLE},
            "vehicle_class": e["car"].vehicle_class,
            "speed_kmh": drive.speed_kmh,
            "payload_kg": drive.payload_kg,
            "road_class": drive.road_class,
        }
        obs = np.concatenate([features_observation(v) for v in (test, *e["refs"])])
        return obs, dict(self._info_now)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        gym.Env.reset(self, seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(self.PINNABLE))
        if unknown:
            raise ParameterError(f"cannot pin {unknown}: the pinnable fields are {self.PINNABLE}")
        rng, r = self.np_random, self.config.ranges
        car = CalibratedCar.draw(rng, r)
        refs = car.references(self.config, rng)  # the calibration phase
        trip = car.test_drive(np.zeros(4), rng, r)
        common, own = draw_drift(rng, r)
        leaks = rng.uniform() >= self.healthy_share
        wheel = CORNERS[int(rng.integers(4))] if leaks else "none"
        start = rng.uniform(0.0, self.leak_start_max * self.drive_length_s)
        rate = rng.uniform(*self.leak_rate_range)
        wheel = options.get("leak_wheel", wheel)
        start = float(options.get("leak_start_s", start))
        rate = float(options.get("leak_rate_pct_per_min", rate))
        if wheel not in (*CORNERS, "none"):
            raise ParameterError(f"leak_wheel must be one of {(*CORNERS, 'none')}, got {wheel!r}")
        if not rate > 0:
            raise ParameterError(f"leak_rate_pct_per_min must be positive, got {rate}")
        self._episode = {
            "car": car,
            "refs": refs,
            "trip": trip,
            "common_pct": common,
            "own_pct": own,
            "leak_wheel": wheel,
            "leak_start_s": np.inf if wheel == "none" else start,
            "leak_rate_pct_per_min": rate,
        }
        self._t = 0
        return self._observe()

    def _declaration(self, declared: np.ndarray) -> tuple[float, bool]:
        """The reward of declaring ``declared`` low now, and whether it was right."""
        e = self._episode
        assert e is not None
        t_now = (self._t + 1) * self.config.duration_s
        right = e["leak_wheel"] != "none" and t_now > e["leak_start_s"]
        if not (right and np.flatnonzero(declared).tolist() == [CORNERS.index(e["leak_wheel"])]):
            return -1.0, False
        if self._leak_at(t_now) < self.alarm_pct:
            return 1.0, True
        crossed = e["leak_start_s"] + 60.0 * self.alarm_pct / e["leak_rate_pct_per_min"]
        return 1.0 - 0.5 * max(0.0, t_now - crossed) / self.drive_length_s, True

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._episode is None:
            raise ParameterError("call reset() before step()")
        declared = self._declared(action)
        empty = np.zeros(self.observation_space.shape, dtype=np.float32)
        if declared.any():
            reward, correct = self._declaration(declared)
            return empty, reward, True, False, {**self._info_now, "correct": correct}
        if self._t + 1 >= self.max_windows:
            return empty, 0.0, False, True, dict(self._info_now)
        self._t += 1
        obs, info = self._observe()
        return obs, 0.0, False, False, info
