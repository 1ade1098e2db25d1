"""Command line of the simulator: ``python -m generator {modes,simulate,dataset} ...``."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence

import numpy as np

from common.cli import (
    SENSOR_HIGHPASS_HELP,
    SENSOR_POSITIONS_HELP,
    ArgumentParser,
    UsageError,
    corner_hz,
    output_file,
    parse_corner_values,
    run_main,
    sensor_positions,
    whole_number,
)
from common.errors import ProjectError
from features.recording import Recording, write_recording
from generator import presets
from generator.calibration import (
    CalibratedConfig,
    FleetRanges,
    generate_calibrated,
    realistic_fleet,
)
from generator.dataset import STORES, DatasetConfig, generate, save
from generator.fleet import VEHICLE_CLASSES, draw_car
from generator.modal import modal_analysis
from generator.nonlinear import DamperSpec
from generator.params import ParameterError, VehicleParams
from generator.road import COHERENCE_MODELS, RoadEvent, RoadSpec
from generator.scenario import ScenarioRanges, with_payload
from generator.simulate import SensorSpec, simulate_drives

PROG = "python -m generator"
ERRORS = (ProjectError, OSError)  # user-input errors: one line each


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description="7-DOF full-vehicle simulator.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)

    def vehicle_args(p: ArgumentParser) -> None:
        p.add_argument("--preset", default="paper", choices=sorted(presets.PRESETS))
        p.add_argument(
            "--deflate",
            action="append",
            default=[],
            metavar="WHEEL=PCT",
            help="tyre pressure loss in percent of nominal, e.g. fl=30 (repeatable)",
        )

    modes = sub.add_parser("modes", help="modal table of the vehicle model")
    vehicle_args(modes)
    modes.add_argument("--json", action="store_true", help="print JSON instead of a table")

    sim = sub.add_parser("simulate", help="simulate a drive and write it as a recording CSV")
    vehicle_args(sim)
    sim.add_argument("--speed-kmh", type=float, default=40.0)
    sim.add_argument("--road", default="B", help="ISO 8608 road class A-H")
    sim.add_argument("--duration-s", type=float, default=120.0)
    sim.add_argument("--fs", type=float, default=200.0, help="sample rate (Hz)")
    sim.add_argument("--noise", type=float, default=0.0, help="noise std / channel RMS")
    sim.add_argument(
        "--sensor-highpass-hz",
        type=corner_hz,
        default=0.0,
        help=SENSOR_HIGHPASS_HELP,
    )
    sim.add_argument(
        "--vehicle-class",
        choices=sorted(VEHICLE_CLASSES),
        help="drive a car of this class of the wide fleet instead of --preset",
    )
    sim.add_argument(
        "--car-seed", type=whole_number(0), default=0, help="which car of --vehicle-class"
    )
    sim.add_argument("--payload-kg", type=float, default=0.0, help="payload on the seats (kg)")
    real = sim.add_argument_group("dampers, sensors and roads as they are (default: off)")
    real.add_argument("--rebound-ratio", type=float, default=1.0, help="rebound / compression")
    real.add_argument("--knee-mps", type=float, default=float("inf"), help="blow-off knee (m/s)")
    real.add_argument("--blowoff-slope", type=float, default=1.0, help="slope above the knee (-)")
    real.add_argument("--tyre-liftoff", action="store_true", help="tyres can leave the road")
    real.add_argument("--noise-mps2", type=float, default=0.0, help="noise floor (m/s^2 RMS)")
    real.add_argument("--drift-mps2", type=float, default=0.0, help="1/f drift (m/s^2 RMS)")
    real.add_argument("--lsb-mps2", type=float, default=0.0, help="ADC step (m/s^2)")
    real.add_argument(
        "--full-scale-mps2", type=float, default=float("inf"), help="sensor range (m/s^2)"
    )
    real.add_argument("--sensor-positions", help=SENSOR_POSITIONS_HELP)
    real.add_argument("--coherence", choices=COHERENCE_MODELS, default="ammon")
    real.add_argument(
        "--speed-profile-kmh",
        help="speed changing within the drive: km/h at equally spaced instants, e.g. 100,30",
    )
    real.add_argument(
        "--pothole",
        action="append",
        default=[],
        metavar="TIME[/DEPTH[/LENGTH[/SIDE]]]",
        help="a raised-cosine pothole (negative depth) or bump: s, m, m, left/right/both "
        "(default depth -0.03, length 0.5, left); repeatable",
    )
    sim.add_argument("--seed", type=whole_number(0), default=0)
    sim.add_argument("--out", required=True, help="output .csv or .csv.gz")

    data = sub.add_parser("dataset", help="generate a dataset of randomised drives (.npz)")
    data.add_argument("--episodes", type=whole_number(1), required=True)
    data.add_argument("--out", required=True, help="output .npz, written atomically")
    data.add_argument(
        "--seed", type=whole_number(0), required=True, help="master seed of the split"
    )
    data.add_argument("--workers", type=whole_number(1), default=1)
    data.add_argument("--duration-s", type=float, default=60.0)
    data.add_argument("--fs", type=float, default=200.0, help="sample rate (Hz)")
    data.add_argument("--store", choices=STORES, default="features")
    data.add_argument("--preset", default="paper", choices=sorted(presets.PRESETS))
    data.add_argument(
        "--car-ids",
        type=whole_number(0),
        nargs=2,
        metavar=("LO", "HI"),
        help="draw each episode's car from cars LO..HI-1 of the preset's pool "
        "(train.py's default splits: 0 50); default: the preset's car itself",
    )
    data.add_argument(
        "--sensor-highpass-hz",
        type=corner_hz,
        default=0.0,
        help=SENSOR_HIGHPASS_HELP,
    )
    data.add_argument(
        "--reference-drives",
        type=whole_number(0),
        default=0,
        metavar="K",
        help="calibrated episodes: cars of the wide fleet, each with K healthy reference "
        "drives and --tests-per-car test drives of 0-4 low tyres (0: the classic episodes)",
    )
    data.add_argument(
        "--tests-per-car",
        type=whole_number(1),
        default=4,
        help="with --reference-drives: test drives per car (its references computed once)",
    )
    data.add_argument(
        "--vehicle-classes",
        default=",".join(VEHICLE_CLASSES),
        help="with --reference-drives: comma-separated classes of the fleet",
    )
    data.add_argument(
        "--realistic-effects",
        action="store_true",
        help="with --reference-drives: randomise nonlinear dampers, the sensors' noise floor, "
        "drift, ADC and positions, the road coherence, changing speed and a wider road "
        "waviness "
        "(generator.calibration.REALISTIC_EFFECTS)",
    )
    data.add_argument("--backend", choices=("local", "dask"), default="local")
    data.add_argument("--scheduler", help="address of a running Dask scheduler")
    return parser


def _vehicle(args) -> VehicleParams:
    if getattr(args, "vehicle_class", None):
        base = draw_car(np.random.default_rng(args.car_seed), args.vehicle_class)
    else:
        base = presets.preset(args.preset)
    if getattr(args, "payload_kg", 0.0):
        if not 0 <= args.payload_kg < 2000:
            raise UsageError(f"--payload-kg must lie in [0, 2000) kg, got {args.payload_kg:g}")
        base = with_payload(base, args.payload_kg)
    return base.with_deflation(parse_corner_values(args.deflate, "--deflate"))


def _modes(args) -> int:
    modes = modal_analysis(_vehicle(args))
    if args.json:
        print(json.dumps({"modes": [mode.to_dict() for mode in modes]}, indent=2))
        return 0
    print(f"{'mode':10s} {'f_hz':>8s} {'f_undamped_hz':>14s} {'zeta':>7s}   shape fl/fr/rl/rr")
    for mode in modes:
        shape = " ".join(f"{v:+.3f}" for v in mode.shape.values())
        freqs = f"{mode.f_hz:8.4f} {mode.f_undamped_hz:14.4f}"
        print(f"{mode.label:10s} {freqs} {mode.zeta:7.4f}   {shape}")
    return 0


def _check_sensor_corner(args) -> None:
    if args.fs > 0 and not args.sensor_highpass_hz < args.fs / 2:
        raise UsageError(
            f"--sensor-highpass-hz {args.sensor_highpass_hz:g} must lie below half the sample "
            f"rate (--fs {args.fs:g}: {args.fs / 2:g} Hz)"
        )


def _event(text: str) -> RoadEvent:
    """``--pothole TIME[/DEPTH[/LENGTH[/SIDE]]]``."""
    parts = text.split("/")
    try:
        numbers = [float(v) for v in parts[:3]]
    except ValueError:
        raise UsageError(f"--pothole: {text!r} is not TIME[/DEPTH[/LENGTH[/SIDE]]]") from None
    side = parts[3] if len(parts) > 3 else "left"
    if len(parts) > 4:
        raise UsageError(f"--pothole: {text!r} has more than four parts")
    try:
        return RoadEvent(*numbers, side=side)  # type: ignore[arg-type]
    except ParameterError as exc:
        raise UsageError(f"--pothole: {exc}") from None


def _speeds(text: str | None) -> tuple[float, ...]:
    """``--speed-profile-kmh 100,30``."""
    if not text:
        return ()
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--speed-profile-kmh: {text!r} is not comma-separated km/h") from None


def _simulate(args) -> int:
    output_file(args.out, "--out")
    _check_sensor_corner(args)
    dx, dy = sensor_positions(args.sensor_positions) if args.sensor_positions else ((0.0,) * 4,) * 2
    drive = simulate_drives(
        _vehicle(args),
        1,
        road=RoadSpec(
            road_class=args.road,
            speed_kmh=args.speed_kmh,
            coherence_model=args.coherence,
            events=tuple(_event(e) for e in args.pothole),
            speed_profile_kmh=_speeds(args.speed_profile_kmh),
        ),
        sensors=SensorSpec(
            fs_hz=args.fs,
            noise=args.noise,
            highpass_hz=args.sensor_highpass_hz,
            noise_mps2=args.noise_mps2,
            drift_mps2=args.drift_mps2,
            lsb_mps2=args.lsb_mps2,
            full_scale_mps2=args.full_scale_mps2,
            dx_m=dx,
            dy_m=dy,
        ),
        dampers=DamperSpec(
            rebound_ratio=args.rebound_ratio,
            knee_mps=args.knee_mps,
            blowoff_slope=args.blowoff_slope,
            tyre_liftoff=args.tyre_liftoff,
        ),
        duration_s=args.duration_s,
        seed=args.seed,
    )[0]
    write_recording(Recording(acc=drive.acc, fs_hz=drive.fs_hz), args.out)
    print(f"wrote {args.out}: {drive.acc.shape[0]} samples at {drive.fs_hz:g} Hz", file=sys.stderr)
    return 0


def _calibrated_dataset(args) -> int:
    from tqdm import tqdm

    if args.backend != "local" or args.store != "features" or args.car_ids:
        raise UsageError(
            "--reference-drives makes feature datasets of the wide fleet on local workers: "
            "not with --backend dask, --store or --car-ids"
        )
    classes = tuple(c.strip() for c in args.vehicle_classes.split(",") if c.strip())
    config = CalibratedConfig(
        episodes=args.episodes,
        seed=args.seed,
        reference_drives=args.reference_drives,
        tests_per_car=args.tests_per_car,
        duration_s=args.duration_s,
        fs_hz=args.fs,
        ranges=(realistic_fleet if args.realistic_effects else FleetRanges)(
            classes=classes, sensor_highpass_hz=args.sensor_highpass_hz
        ),
    )
    output_file(args.out, "--out")
    bar = tqdm(total=config.episodes, unit="episode", desc="drives", file=sys.stderr, delay=1.0)
    with bar:
        arrays = generate_calibrated(config, workers=args.workers, progress=bar.update)
    save(arrays, args.out)
    print(
        f"wrote {args.out}: {config.episodes} test episodes of {config.cars} cars, "
        f"{config.reference_drives} reference drives each",
        file=sys.stderr,
    )
    return 0


def _dataset(args) -> int:
    from tqdm import tqdm

    from common.workers import keep_freed_memory

    keep_freed_memory()  # this process does the work with --workers 1

    _check_sensor_corner(args)
    if args.reference_drives:
        return _calibrated_dataset(args)
    if args.realistic_effects:
        raise UsageError("--realistic-effects goes with --reference-drives (calibrated datasets)")
    config = DatasetConfig(
        episodes=args.episodes,
        seed=args.seed,
        duration_s=args.duration_s,
        fs_hz=args.fs,
        store=args.store,
        preset=args.preset,
        ranges=ScenarioRanges(
            car_ids=None if args.car_ids is None else tuple(args.car_ids),
            sensor_highpass_hz=args.sensor_highpass_hz,
        ),
    )
    output_file(args.out, "--out")
    if args.scheduler and args.backend != "dask":
        raise UsageError("--scheduler needs --backend dask")
    # The bar shows after a second: errors found at once (an unreachable scheduler, a
    # missing extra) stay one line, and instant jobs draw no bar.
    bar = tqdm(total=config.episodes, unit="episode", desc="drives", file=sys.stderr, delay=1.0)
    with bar:
        arrays = generate(
            config,
            workers=args.workers,
            backend=args.backend,
            scheduler=args.scheduler,
            progress=bar.update,
        )
    save(arrays, args.out)
    print(f"wrote {args.out}: {config.episodes} episodes", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    commands = {"modes": _modes, "simulate": _simulate, "dataset": _dataset}
    return commands[args.command](args)


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, ERRORS))
