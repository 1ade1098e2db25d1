"""Gymnasium environments: diagnose the under-inflated tyre from body vibration."""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from features.errors import IdentificationError
from features.identify import min_duration_s
from features.preprocess import DEFAULT_BANDS, resampling_ratio
from features.recording import MIN_FS_HZ
from features.vector import SCHEMA, extract_features
from generator import presets
from generator.params import CORNERS, ParameterError, VehicleParams
from generator.scenario import FAULT_CLASSES, Scenario, ScenarioRanges, draw_scenario
from generator.simulate import SensorSpec, simulate_drives

ACC_BOUND = 100.0
"""Bound of the raw observation (m/s^2): 10 g, far beyond any body acceleration."""
FEATURE_BOUND = 1.0e4
"""Bound of the feature observation (it holds Hz, %, m/s^2 and -1..1 shapes)."""


def features_observation(features: np.ndarray) -> np.ndarray:
    """A feature vector as an observation: modes not found (NaN) set to 0, float32."""
    clean = np.nan_to_num(features, nan=0.0, posinf=FEATURE_BOUND, neginf=-FEATURE_BOUND)
    return np.clip(clean, -FEATURE_BOUND, FEATURE_BOUND).astype(np.float32)


def shortest_record_s() -> float:
    """Shortest window the feature extraction accepts with the default bands (s)."""
    return max(min_duration_s(band, 4) for band in DEFAULT_BANDS)


def check_feature_window(duration_s: float, fs_hz: float) -> None:
    """Raise ParameterError unless SSI features can be made of such windows."""
    shortest = shortest_record_s()
    if duration_s < shortest:
        raise ParameterError(
            f"duration_s = {duration_s:g} s is too short for SSI features "
            f"(at least {shortest:.1f} s)"
        )
    if not fs_hz > MIN_FS_HZ:
        raise ParameterError(
            f"fs_hz = {fs_hz:g} Hz is too low for SSI features (the wheel band needs more "
            f"than {MIN_FS_HZ:g} Hz)"
        )
    for band in DEFAULT_BANDS:
        try:
            resampling_ratio(fs_hz, band.fs_hz)
        except IdentificationError as exc:
            raise ParameterError(f"fs_hz = {fs_hz:g} Hz: {exc}") from None


class TyreFaultEnv(gym.Env):
    """Which tyre is under-inflated? One drive, one diagnosis.

    ## Description
    Each episode is one drive of a car (the 7-DOF model of :mod:`generator`) on
    a random ISO 8608 road. Unless the scenario is healthy, one tyre has lost
    pressure. The agent sees the vertical accelerations of the four body corners
    (or their SSI features) and names the faulty tyre. This is a contextual
    bandit: the episode ends after the one diagnosis.

    ## Observation space
    ``observation="raw"`` (default): ``Box(-100, 100, (window, 4), float32)``, the
    body accelerations (m/s^2) at fl, fr, rl, rr, ``window = duration_s * fs_hz``
    samples. ``observation="features"``: ``Box(-1e4, 1e4, (104,), float32)``, the
    SSI feature vector of :data:`features.vector.SCHEMA` with modes not found set
    to 0 (their ``found`` mask is 0).

    ## Action space
    ``Discrete(5)``: 0 none (healthy), 1 fl, 2 fr, 3 rl, 4 rr.

    ## Reward
    +1 for the correct wheel (or "none" on a healthy car), 0 otherwise.

    ## Episode end
    ``terminated`` after the first action; never ``truncated``.

    ## Info
    ``reset`` and ``step`` return the ground truth: ``wheel``, ``label`` (the
    correct action), ``deflation_pct``, ``pressures_bar`` (all four), and every
    randomised nuisance value of :class:`generator.scenario.Scenario`. ``step``
    adds ``correct`` and ``deflation_error_pct``: the absolute error of the
    agent's deflation estimate, which it may set on the ``predicted_deflation_pct``
    attribute (of ``env.unwrapped``) before ``step``; None when it did not.

    ## Randomised quantities (per reset, from ``np_random``)

    ================================  ==================================  ========
    quantity                          default range                       unit
    ================================  ==================================  ========
    healthy scenario                  probability 0.2                     -
    faulty wheel                      uniform over fl, fr, rl, rr         -
    deflation of the faulty tyre      uniform 10-50                       %
    healthy tyres' pressure           nominal +- 5                        %
    speed                             uniform 20-120                      km/h
    ISO 8608 road class               uniform over A, B, C, D             -
    payload                           uniform 0-300                       kg
    springs, dampers, unsprung mass   +- 3 per corner                     %
    sensor noise                      uniform 0.005-0.03 of channel RMS   -
    sensor gain error                 +- 3 per channel                    %
    road realisation                  random phases                       -
    ================================  ==================================  ========

    Fixed for every drive (not drawn): the sensors' AC-coupling corner
    ``sensor_highpass_hz``, 0 (flat to DC) by default; piezoelectric sensors like
    the paper's roll off near 0.5 Hz.

    ## Arguments
    ``preset`` or ``vehicle``: the base car (``paper`` by default). ``ranges``: a
    :class:`~generator.scenario.ScenarioRanges` (or its fields as keyword
    arguments, e.g. ``healthy_share=0.5``). ``duration_s`` (60) and ``fs_hz``
    (200): the window. ``observation``: ``raw`` or ``features``.
    ``reset(options=...)`` pins any scenario field, e.g. ``{"wheel": "fl",
    "deflation_pct": 30, "speed_kmh": 40, "road_class": "B"}``; the labels follow
    what is pinned (:func:`generator.scenario.draw_scenario`): a ``deflation_pct``
    above 0 alone makes the car faulty at the drawn wheel, and pinned
    ``tyre_deflation_pct`` decide ``wheel`` and ``deflation_pct``.

    ## Example
    >>> import gymnasium as gym
    >>> env = gym.make("TyreFault-v0", observation="features")
    >>> obs, info = env.reset(seed=0, options={"wheel": "fl", "deflation_pct": 30})
    >>> obs.shape, info["wheel"], info["label"]
    ((104,), 'fl', 1)
    >>> obs, reward, terminated, truncated, info = env.step(1)  # declare fl
    >>> reward, terminated, truncated
    (1.0, True, False)

    ## Version History
    * v0: Initial version (``TyreFault-v0``). The feature observation is
      :data:`features.vector.SCHEMA`, whose ``version`` names its layout; the
      sensors' optional AC coupling (``sensor_highpass_hz``, off by default) leaves
      every other draw as it was.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        preset: str = "paper",
        vehicle: VehicleParams | None = None,
        ranges: ScenarioRanges | None = None,
        duration_s: float = 60.0,
        fs_hz: float = 200.0,
        observation: str = "raw",
        **range_overrides: Any,
    ) -> None:
        if observation not in ("raw", "features"):
            raise ParameterError(f"observation must be 'raw' or 'features', got {observation!r}")
        if not (duration_s > 0 and fs_hz > 0):
            raise ParameterError("duration_s and fs_hz must be positive")
        if observation == "features":
            check_feature_window(duration_s, fs_hz)
        self.vehicle = vehicle or presets.preset(preset)
        base = ranges or ScenarioRanges()
        self.ranges = (
            base if not range_overrides else ScenarioRanges(**{**base.__dict__, **range_overrides})
        )
        # A sensor corner at or above Nyquist is refused here rather than at reset.
        SensorSpec(fs_hz=fs_hz, highpass_hz=self.ranges.sensor_highpass_hz)
        self.duration_s = float(duration_s)
        self.fs_hz = float(fs_hz)
        self.observation_mode = observation
        self.window = round(duration_s * fs_hz)
        self.action_space = spaces.Discrete(len(FAULT_CLASSES))
        if observation == "raw":
            self.observation_space = spaces.Box(
                -ACC_BOUND, ACC_BOUND, shape=(self.window, 4), dtype=np.float32
            )
        else:
            self.observation_space = spaces.Box(
                -FEATURE_BOUND, FEATURE_BOUND, shape=(len(SCHEMA.names),), dtype=np.float32
            )
        self.scenario: Scenario | None = None
        self.predicted_deflation_pct: float | None = None

    def _current(self) -> Scenario:
        """The scenario in force now (the whole episode's, here)."""
        if self.scenario is None:
            raise RuntimeError("call reset() before step()")
        return self.scenario

    def _info(self) -> dict[str, Any]:
        scenario = self._current()
        info = scenario.to_info()
        info["label"] = scenario.label
        info["pressures_bar"] = scenario.pressures_bar(self.vehicle)
        return info

    def simulate_window(self, scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
        """Body accelerations of one window of ``scenario``, float32 (m/s^2)."""
        drive = simulate_drives(
            scenario.vehicle(self.vehicle),
            1,
            road=scenario.road(),
            sensors=scenario.sensors(self.fs_hz),
            duration_s=self.duration_s,
            seed=rng,
        )[0]
        return np.clip(drive.acc, -ACC_BOUND, ACC_BOUND).astype(np.float32)

    def _observe(self, scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
        raw = self.simulate_window(scenario, rng)
        if self.observation_mode == "features":
            # Features of the float32 window, as a dataset stores them.
            return features_observation(extract_features(raw.astype(np.float64), self.fs_hz))
        return raw

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.scenario = draw_scenario(self.np_random, self.ranges, options)
        self.predicted_deflation_pct = None
        return self._observe(self.scenario, self.np_random), self._info()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._current()
        if not self.action_space.contains(action):
            raise ParameterError(f"action must be an integer in 0..4, got {action!r}")
        info = self._diagnosis_info(int(action))
        obs = np.zeros(self.observation_space.shape, dtype=np.float32)
        return obs, float(info["correct"]), True, False, info

    def _diagnosis_info(self, action: int) -> dict[str, Any]:
        """``info`` after a diagnosis: the truth, ``correct`` and ``deflation_error_pct``."""
        info = self._info()
        info["correct"] = action == info["label"]
        info["deflation_error_pct"] = (
            None
            if self.predicted_deflation_pct is None
            else abs(self.predicted_deflation_pct - info["deflation_pct"])
        )
        return info


class TyreFaultOnlineEnv(TyreFaultEnv):
    """Online condition monitoring: watch a long drive and raise the alarm in time.

    ## Description
    An episode is a drive of ``max_windows`` consecutive windows of
    ``duration_s`` each. With probability ``1 - healthy_share`` one tyre starts to
    leak at a random time (uniform over the first ``leak_start_max`` of the
    drive): until then it is a healthy tyre, within ``healthy_scatter_pct`` of
    nominal like the others; from then its pressure falls linearly at
    ``leak_rate_pct_per_min`` (drawn per episode) down to at most the top of
    ``deflation_pct`` below nominal. Each window is
    simulated at the pressure of its mid-point (the leak is slow against the
    car's dynamics, whose memory is about a second) on a fresh stretch of road.

    ## Observation space
    As :class:`TyreFaultEnv`, one window per step.

    ## Action space
    ``Discrete(5)``: 0 wait, 1-4 declare fl, fr, rl, rr under-inflated.

    ## Reward
    Declaring the leaking tyre once it has lost at least ``alarm_pct`` (20 %: UN
    R141's threshold) earns ``1 - 0.5 * delay / drive length``, ``delay`` the time
    since it crossed ``alarm_pct``; declaring it before that, as early detection,
    earns 1. Declaring a healthy tyre, or any tyre on a healthy car: -1 (false
    alarm). Waiting: 0.

    ## Episode end
    ``terminated`` on any declaration; ``truncated`` after ``max_windows`` windows.

    ## Info
    As :class:`TyreFaultEnv`, for the current window: ``deflation_pct`` at its
    mid-point (the leaking tyre's loss below nominal once its leak has begun, 0
    before), and ``wheel`` and ``label`` (the action rewarded at its end) naming
    the leaking tyre once its leak has begun, "none" and 0 before. Plus ``t_s``
    (time at the window's end), ``leak_wheel`` (the tyre that leaks in this
    episode, or "none"), ``leak_start_s`` and ``leak_rate_pct_per_min``.

    ## Arguments
    Those of :class:`TyreFaultEnv`, but windows of ``duration_s`` 30 s by default
    (a 10-minute drive), and ``max_windows`` (20), ``alarm_pct`` (20),
    ``leak_rate_pct_per_min`` range (1-10), ``leak_start_max`` (0.5 of the drive).
    ``reset(options=...)`` pins scenario fields as there, and ``leak_start_s`` and
    ``leak_rate_pct_per_min``; the deflation follows from the leak, so pinning
    ``deflation_pct`` or ``tyre_deflation_pct`` is refused.

    ## Version History
    * v0: Initial version (``TyreFaultOnline-v0``), built on :class:`TyreFaultEnv`'s v0.
    """

    def __init__(
        self,
        *args: Any,
        max_windows: int = 20,
        alarm_pct: float = 20.0,
        leak_rate_pct_per_min: tuple[float, float] = (1.0, 10.0),
        leak_start_max: float = 0.5,
        **kwargs: Any,
    ) -> None:
        kwargs.setdefault("duration_s", 30.0)
        super().__init__(*args, **kwargs)
        if max_windows < 1:
            raise ParameterError(f"max_windows must be at least 1, got {max_windows}")
        self.max_windows = int(max_windows)
        self.alarm_pct = float(alarm_pct)
        self.leak_rate_range = tuple(float(v) for v in leak_rate_pct_per_min)
        self.leak_start_max = float(leak_start_max)
        self._t = 0
        self._leak_start_s = np.inf
        self._leak_rate = 0.0
        self._leak_from_pct = 0.0

    @property
    def drive_length_s(self) -> float:
        """Length of a whole episode's drive (s)."""
        return self.max_windows * self.duration_s

    def _leaking_tyre_at(self, t_s: float) -> float:
        """Pressure loss of the leaking tyre at ``t_s`` (% of nominal; negative above)."""
        lost = self._leak_rate * max(0.0, t_s - self._leak_start_s) / 60.0
        return float(min(self._leak_from_pct + lost, self.ranges.deflation_pct[1]))

    def _deflation_at(self, t_s: float) -> float:
        """The label's deflation at ``t_s``: the leaking tyre's loss once it leaks, else 0."""
        if self.scenario is None or not t_s > self._leak_start_s:
            return 0.0
        return max(0.0, self._leaking_tyre_at(t_s))

    def _current(self) -> Scenario:
        """The scenario of the current window: the leaking tyre at its mid-window pressure."""
        if self.scenario is None:
            raise RuntimeError("call reset() before step()")
        mid = (self._t + 0.5) * self.duration_s
        tyres = list(self.scenario.tyre_deflation_pct)
        deflation = self._deflation_at(mid)
        if self.scenario.wheel != "none":
            tyres[CORNERS.index(self.scenario.wheel)] = self._leaking_tyre_at(mid)
        return Scenario(
            **{
                **self.scenario.__dict__,
                "deflation_pct": deflation,
                "tyre_deflation_pct": tuple(tyres),
            }
        )

    def _info(self) -> dict[str, Any]:
        assert self.scenario is not None
        info = super()._info()
        t_end = (self._t + 1) * self.duration_s
        if not t_end > self._leak_start_s:  # no leak yet: the car is healthy so far
            info.update(wheel="none", label=0)
        info.update(
            t_s=t_end,
            leak_wheel=self.scenario.wheel,
            leak_start_s=float(self._leak_start_s),
            leak_rate_pct_per_min=self._leak_rate,
        )
        return info

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        gym.Env.reset(self, seed=seed)
        self.predicted_deflation_pct = None
        options = dict(options or {})
        pinned_deflation = {"deflation_pct", "tyre_deflation_pct"} & options.keys()
        if pinned_deflation:
            raise ParameterError(
                f"options {sorted(pinned_deflation)}: an online episode's deflation follows "
                "from its leak; pin leak_start_s and leak_rate_pct_per_min instead"
            )
        leak_start = options.pop("leak_start_s", None)
        leak_rate = options.pop("leak_rate_pct_per_min", None)
        self.scenario = draw_scenario(self.np_random, self.ranges, options)
        start = self.np_random.uniform(0.0, self.leak_start_max * self.drive_length_s)
        rate = self.np_random.uniform(*self.leak_rate_range)
        self._leak_start_s = float(start if leak_start is None else leak_start)
        self._leak_rate = float(rate if leak_rate is None else leak_rate)
        scatter = self.ranges.healthy_scatter_pct
        self._leak_from_pct = float(self.np_random.uniform(-scatter, scatter))
        if self.scenario.wheel == "none":
            self._leak_start_s = np.inf
        self._t = 0
        return self._observe(self._current(), self.np_random), self._info()

    def _declaration_reward(self, action: int) -> float:
        assert self.scenario is not None
        if action != self.scenario.label:
            return -1.0
        t_now = (self._t + 1) * self.duration_s
        if self._deflation_at(t_now) < self.alarm_pct:
            return 1.0 if t_now > self._leak_start_s else -1.0
        to_alarm = max(0.0, self.alarm_pct - self._leak_from_pct)  # 0: at the alarm from the start
        crossed = self._leak_start_s + (60.0 * to_alarm / self._leak_rate if to_alarm else 0.0)
        return 1.0 - 0.5 * max(0.0, t_now - crossed) / self.drive_length_s

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._current()
        if not self.action_space.contains(action):
            raise ParameterError(f"action must be an integer in 0..4, got {action!r}")
        if int(action) != 0:
            info = self._diagnosis_info(int(action))
            reward = self._declaration_reward(int(action))
            obs = np.zeros(self.observation_space.shape, dtype=np.float32)
            return obs, reward, True, False, info
        self._t += 1
        truncated = self._t >= self.max_windows
        if truncated:
            self._t -= 1
            obs = np.zeros(self.observation_space.shape, dtype=np.float32)
            return obs, 0.0, False, True, self._info()
        return self._observe(self._current(), self.np_random), 0.0, False, False, self._info()
