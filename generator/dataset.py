"""Datasets of simulated drives: parallel, sharded, reproducible, written atomically.

Every episode ``i`` of a dataset with master seed ``S`` is an independent
:class:`~generator.env.TyreFaultEnv` reset with its own seed, the ``i``-th child of
``numpy.random.SeedSequence(S)``: the contents do not depend on how episodes are
split into shards or spread over workers. Train, validation and test splits are
datasets with different master seeds; child seeds of different masters are
independent streams, so no scenario appears in two splits (``episode_seed`` is
stored per episode, and the test suite checks the splits are disjoint).

File layout (``.npz``, one array per key):

====================  ====================  ===========================================
key                   shape, dtype          meaning
====================  ====================  ===========================================
features              (N, 104) float64       SSI feature vector, NaN where not found
raw                   (N, window, 4) f32    body accelerations (m/s^2), ``--store raw``
label                 (N,) int64            0 none, 1 fl, 2 fr, 3 rl, 4 rr
wheel                 (N,) str              the same as names
deflation_pct         (N,) float64          faulty tyre's pressure loss (%), 0 healthy
pressures_bar         (N, 4) float64        all four tyre pressures (bar)
episode_seed          (N,) uint64           seed of the episode's reset
<scenario fields>     (N,) or (N, 4)        speed_kmh, road_class, payload_kg, noise,
                                            gain, spring_factor, damper_factor,
                                            unsprung_factor, tyre_deflation_pct,
                                            car_id (-1: the base car),
                                            sensor_highpass_hz (0: flat to DC)
meta                  () str                JSON: generator version, code fingerprint
                                            (:func:`code_fingerprint`), full config,
                                            master seed, feature schema, classes
====================  ====================  ===========================================
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import zipfile
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from common.io import atomic_path, existing_file
from common.workers import prepare_worker
from features.vector import SCHEMA, FeatureSchema, extract_features
from generator.env import TyreFaultEnv, check_feature_window
from generator.params import ParameterError
from generator.scenario import FAULT_CLASSES, ScenarioRanges
from generator.simulate import MAX_DRIVE_SAMPLES, SensorSpec

STORES = ("features", "raw", "both")
DASK_WORKER_WAIT_S = 30.0
"""How long a Dask scheduler may stay without workers before the run is refused (s)."""
MAX_EPISODES = 10_000_000
"""Most episodes per file (-): a dataset is assembled in memory before its atomic write,
and 10 million feature vectors alone take 8 GB."""
SHARD_SIZE = 25
"""Episodes per shard: small enough to balance two workers, large enough to amortise."""
_SCENARIO_COLUMNS = (
    "speed_kmh",
    "road_class",
    "payload_kg",
    "noise",
    "gain",
    "spring_factor",
    "damper_factor",
    "unsprung_factor",
    "tyre_deflation_pct",
    "car_id",
    "sensor_highpass_hz",
)


MAX_WINDOW_SAMPLES = MAX_DRIVE_SAMPLES
"""Most samples per episode window (about 2.9 h at 200 Hz; 32 MB per raw window)."""


class DatasetError(ParameterError):
    """A dataset file is missing, unreadable or not what the caller needs."""


@dataclass(frozen=True)
class DatasetConfig:
    """Everything that defines a dataset's contents.

    Parameters
    ----------
    episodes : int
        Number of drives.
    seed : int
        Master seed.
    duration_s, fs_hz : float
        Window length (s) and sample rate (Hz).
    store : {"features", "raw", "both"}
        What to keep of each drive.
    preset : str
        Base vehicle (a :mod:`generator.presets` name).
    ranges : ScenarioRanges
        Randomisation ranges.
    """

    episodes: int
    seed: int
    duration_s: float = 60.0
    fs_hz: float = 200.0
    store: str = "features"
    preset: str = "paper"
    ranges: ScenarioRanges = field(default_factory=ScenarioRanges)

    def __post_init__(self) -> None:
        if not 1 <= self.episodes <= MAX_EPISODES:
            raise ParameterError(
                f"episodes must be between 1 and {MAX_EPISODES:,}, got {self.episodes:,}: "
                "make larger datasets as several files with different seeds"
            )
        if self.store not in STORES:
            raise ParameterError(f"store must be one of {', '.join(STORES)}, got {self.store!r}")
        if self.seed < 0:
            raise ParameterError(f"seed must be a non-negative integer, got {self.seed}")
        if not (0 < self.duration_s < np.inf and 0 < self.fs_hz < np.inf):
            raise ParameterError(
                f"duration_s and fs_hz must be positive and finite, got {self.duration_s} "
                f"and {self.fs_hz}"
            )
        if self.duration_s * self.fs_hz > MAX_WINDOW_SAMPLES:
            raise ParameterError(
                f"a window of {self.duration_s:g} s at {self.fs_hz:g} Hz has more than "
                f"{MAX_WINDOW_SAMPLES:,} samples: datasets hold drive segments, use shorter ones"
            )
        if self.store != "raw":
            check_feature_window(self.duration_s, self.fs_hz)
        SensorSpec(fs_hz=self.fs_hz, highpass_hz=self.ranges.sensor_highpass_hz)

    def to_dict(self) -> dict[str, Any]:
        """JSON view."""
        return dataclasses.asdict(self)


def episode_seeds(seed: int, start: int, stop: int) -> np.ndarray:
    """Reset seeds of episodes ``start .. stop - 1`` of a dataset with master ``seed``.

    Episode ``i``'s is the state of ``SeedSequence(seed).spawn(i + 1)[i]``, built
    directly from its spawn key ``(i,)``, so a shard costs the same wherever it lies.
    """
    children = (np.random.SeedSequence(seed, spawn_key=(i,)) for i in range(start, stop))
    return np.array([c.generate_state(1, dtype=np.uint64)[0] for c in children], dtype=np.uint64)


def run_shard(config: DatasetConfig, start: int, stop: int) -> dict[str, np.ndarray]:
    """Simulate (and analyse) episodes ``start .. stop - 1``; arrays keyed as in the file."""
    env = TyreFaultEnv(
        preset=config.preset,
        ranges=config.ranges,
        duration_s=config.duration_s,
        fs_hz=config.fs_hz,
        observation="raw",
    )
    seeds = episode_seeds(config.seed, start, stop)
    rows: dict[str, list[Any]] = {"raw": [], "features": [], "episode_seed": list(seeds)}
    for name in ("label", "wheel", "deflation_pct", "pressures_bar", *_SCENARIO_COLUMNS):
        rows[name] = []
    for s in seeds:
        raw, info = env.reset(seed=int(s))
        for name in rows:
            if name in info:
                rows[name].append(info[name])
        if config.store in ("raw", "both"):
            rows["raw"].append(raw)
        if config.store in ("features", "both"):
            rows["features"].append(extract_features(raw.astype(np.float64), config.fs_hz))
    out = {name: np.asarray(values) for name, values in rows.items() if values}
    out["episode_seed"] = out["episode_seed"].astype(np.uint64)
    return out


def _shards(episodes: int) -> list[tuple[int, int]]:
    return [(a, min(a + SHARD_SIZE, episodes)) for a in range(0, episodes, SHARD_SIZE)]


def _local_results(
    config: DatasetConfig, workers: int
) -> Iterator[tuple[tuple[int, int], dict[str, np.ndarray]]]:
    shards = _shards(config.episodes)
    if workers <= 1:
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1, user_api="blas"):  # the caller's setting comes back after
            for a, b in shards:
                yield (a, b), run_shard(config, a, b)
        return
    with ProcessPoolExecutor(max_workers=workers, initializer=prepare_worker) as pool:
        futures = {pool.submit(run_shard, config, a, b): (a, b) for a, b in shards}
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        except BaseException:  # Ctrl-C, an error, a consumer that stops: drop the queue
            pool.shutdown(cancel_futures=True)
            raise


def _dask_results(
    config: DatasetConfig, scheduler: str | None, workers: int
) -> Iterator[tuple[tuple[int, int], dict[str, np.ndarray]]]:
    try:
        from dask.distributed import Client, LocalCluster
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise ParameterError(
            "--backend dask needs Dask distributed: pip install 'dask[distributed]'"
        ) from None
    shards = _shards(config.episodes)
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (ValueError, OSError, TimeoutError) as exc:
            message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ParameterError(
                f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({message})"
            ) from None
    else:
        client = Client(LocalCluster(n_workers=max(1, workers), threads_per_worker=1))
    with client:
        try:
            client.wait_for_workers(1, timeout=DASK_WORKER_WAIT_S)
        except TimeoutError:
            raise ParameterError(
                f"--scheduler {scheduler}: no Dask worker joined it within "
                f"{DASK_WORKER_WAIT_S:g} s; start some with `dask worker {scheduler}`"
            ) from None
        client.run(prepare_worker)
        futures = {client.submit(run_shard, config, a, b, pure=False): (a, b) for a, b in shards}
        for future in dask_completed(futures):
            yield futures[future], future.result()


def generate(
    config: DatasetConfig,
    workers: int = 1,
    backend: str = "local",
    scheduler: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, np.ndarray]:
    """Make a dataset's arrays (see the module docstring), episodes in seed order.

    Parameters
    ----------
    config : DatasetConfig
        What to make.
    workers : int
        Local processes (or Dask workers of a local cluster).
    backend : {"local", "dask"}
        Process pool on this machine, or a Dask distributed cluster.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``).
    progress : callable, optional
        Called with the number of episodes finished in each completed shard.
    """
    if workers < 1:
        raise ParameterError(f"workers must be at least 1, got {workers}")
    if backend == "local":
        results = _local_results(config, workers)
    elif backend == "dask":
        results = _dask_results(config, scheduler, workers)
    else:
        raise ParameterError(f"backend must be 'local' or 'dask', got {backend!r}")
    parts: dict[int, dict[str, np.ndarray]] = {}
    for (a, b), arrays in results:
        parts[a] = arrays
        if progress:
            progress(b - a)
    arrays = concatenate_shards(parts)
    arrays["meta"] = np.array(json.dumps(dataset_meta(config), sort_keys=True))
    return arrays


def concatenate_shards(parts: dict[int, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """One array per key from shards keyed by their first episode, in episode order."""
    ordered = [parts[a] for a in sorted(parts)]
    return {name: np.concatenate([p[name] for p in ordered]) for name in ordered[0]}


def dataset_meta(config: Any) -> dict[str, Any]:
    """A dataset file's ``meta`` (module docstring) for ``config`` (any dataset
    configuration with ``to_dict()`` and ``seed``)."""
    from generator import __version__

    return {
        "generator_version": __version__,
        "code_fingerprint": code_fingerprint(),
        "config": config.to_dict(),
        "seed": config.seed,
        "feature_schema": SCHEMA.to_dict(),
        "classes": list(FAULT_CLASSES),
    }


def save(arrays: dict[str, np.ndarray], path: str | os.PathLike[str]) -> None:
    """Write dataset arrays to ``path`` (.npz) atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


@dataclass(frozen=True)
class Dataset:
    """A dataset loaded from disk.

    Attributes
    ----------
    arrays : dict of str to ndarray
        Every stored array (see the module docstring).
    meta : dict
        Decoded metadata.
    path : str
        Where it came from.
    """

    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    path: str

    def __len__(self) -> int:
        return int(self.arrays["label"].shape[0])

    @property
    def schema(self) -> FeatureSchema:
        """Feature schema the features were made with."""
        return FeatureSchema.from_dict(self.meta["feature_schema"])

    @property
    def features(self) -> np.ndarray:
        """Feature matrix (N, F); raises DatasetError if the file holds only raw windows."""
        if "features" not in self.arrays:
            raise DatasetError(f"{self.path}: holds no features (made with --store raw)")
        return self.arrays["features"]

    def require_schema(self, schema: FeatureSchema) -> None:
        """Raise DatasetError unless the file holds features that follow ``schema``."""
        self.features  # noqa: B018 (a file of raw windows only is refused here)
        if self.schema != schema:
            raise DatasetError(
                f"{self.path}: feature schema {self.schema.version} ({len(self.schema.names)} "
                f"features) differs from the expected {schema.version} ({len(schema.names)})"
            )


def load(path: str | os.PathLike[str]) -> Dataset:
    """Read a dataset file; a clear :class:`DatasetError` if it is not one."""
    path = existing_file(path, DatasetError)
    try:
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):  # a single .npy array
            raise ValueError("a single array")
        with data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        # numpy's own message may advise an unsafe pickle load: not for a foreign file.
        raise DatasetError(
            f"{path}: not a readable dataset (.npz) file ({type(exc).__name__}: damaged, "
            "not an .npz, or holding Python objects)"
        ) from None
    missing = [name for name in ("label", "deflation_pct", "meta") if name not in arrays]
    if missing:
        raise DatasetError(f"{path}: not a dataset of this project (missing {', '.join(missing)})")
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except json.JSONDecodeError:
        raise DatasetError(f"{path}: its metadata is not valid JSON") from None
    if not isinstance(meta, dict) or not {"feature_schema", "config"} <= meta.keys():
        raise DatasetError(f"{path}: its metadata lacks the feature schema or the config")
    n = arrays["label"].shape[0] if arrays["label"].ndim else -1
    ragged = [name for name, a in arrays.items() if a.ndim == 0 or a.shape[0] != n]
    if ragged:
        raise DatasetError(f"{path}: {', '.join(ragged)} do not hold one row per episode")
    try:
        schema = FeatureSchema.from_dict(meta["feature_schema"])
    except (AttributeError, KeyError, TypeError):
        raise DatasetError(f"{path}: its feature schema is malformed") from None
    features = arrays.get("features")
    if features is not None and (features.ndim != 2 or features.shape[1] != len(schema.names)):
        raise DatasetError(
            f"{path}: features of shape {features.shape} do not match the "
            f"{len(schema.names)} names of its feature schema {schema.version}"
        )
    _check_values(path, arrays, meta["config"])
    return Dataset(arrays=arrays, meta=meta, path=str(path))


def _check_values(path: Path, arrays: dict[str, np.ndarray], config: Any) -> None:
    """Labels, numbers and the window: what every reader of a dataset relies on."""
    label = arrays["label"]
    if not np.issubdtype(label.dtype, np.integer):
        found = f"{label.dtype} values"
    elif label.size and not 0 <= label.min() <= label.max() < len(FAULT_CLASSES):
        found = f"values {label.min()} to {label.max()}"
    else:
        found = None
    if found:
        raise DatasetError(
            f"{path}: label must hold integers 0-{len(FAULT_CLASSES) - 1} "
            f"({', '.join(FAULT_CLASSES)}), got {found}"
        )
    for name in ("deflation_pct", "pressures_bar", "features", "raw"):
        if name in arrays and not np.issubdtype(arrays[name].dtype, np.floating):
            raise DatasetError(f"{path}: {name} must hold numbers, got {arrays[name].dtype}")
    for key in ("duration_s", "fs_hz"):
        value = config.get(key) if isinstance(config, dict) else None
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise DatasetError(f"{path}: its config lacks a positive {key} (got {value!r})")


_NOT_IN_DATASETS = ("__main__.py", "plots.py")
"""Modules of ``generator/`` and ``features/`` that take no part in making a dataset
(command lines, figures)."""


@functools.cache
def code_fingerprint() -> str:
    """Hash of the simulator's and the feature extraction's source code.

    Part of every cache key and of every dataset's metadata, so a cached dataset
    is never reused by code that would make it differently; read once per process.
    """
    import hashlib

    import features
    import generator

    digest = hashlib.sha256()
    for package in (generator, features):
        for source in sorted(Path(package.__file__).parent.glob("*.py")):
            if source.name in _NOT_IN_DATASETS:
                continue
            digest.update(source.name.encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()


def config_key(config: DatasetConfig) -> str:
    """Short stable hash of a configuration and of the code, for cache file names."""
    import hashlib

    text = json.dumps(
        {"config": config.to_dict(), "code": code_fingerprint(), "schema": SCHEMA.version},
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def cached(
    config: DatasetConfig, cache_dir: str | os.PathLike[str], name: str, workers: int = 1
) -> Dataset:
    """Load the dataset of ``config`` from ``cache_dir``, or generate (tqdm bar) and cache it."""
    path = Path(cache_dir) / f"{name}-seed{config.seed}-n{config.episodes}-{config_key(config)}.npz"
    if not path.is_file():
        from tqdm import tqdm

        with tqdm(total=config.episodes, desc=f"{name} drives", unit="drive") as bar:
            save(generate(config, workers=workers, progress=bar.update), path)
    return load(path)
