"""Command line of the identification: ``python -m features ssi drive.csv ...``."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from common.cli import (
    CORRECTED,
    SENSOR_HIGHPASS_HELP,
    ArgumentParser,
    UsageError,
    corner_hz,
    output_folder,
    run_main,
    warn,
    whole_number,
)
from common.errors import ProjectError
from features.analysis import Analysis, analyse
from features.errors import IdentificationError
from features.plots import plot_mode_shapes, plot_stabilization
from features.recording import CHANNELS, analysis_samples, read_recording
from features.ssi import METHODS

PROG = "python -m features"
ERRORS = (ProjectError, OSError)  # user-input errors: one line each


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description="Output-only modal identification (SSI).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    ssi = sub.add_parser("ssi", help="identify the modes of a recording")
    ssi.add_argument("recording", help="recording CSV (time,fl,fr,rl,rr), .csv or .csv.gz")
    ssi.add_argument("--method", choices=METHODS, default="cov", help="SSI-cov or SSI-data")
    ssi.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ssi.add_argument("--plot-dir", help="write stabilization.png and mode_shapes.png here")
    ssi.add_argument("--fs", type=float, help="sample rate (Hz) of a CSV without a time column")
    ssi.add_argument(
        "--sensor-highpass-hz",
        type=corner_hz,
        default=0.0,
        help=SENSOR_HIGHPASS_HELP + CORRECTED,
    )
    _study_parser(sub)
    return parser


def _study_parser(sub) -> None:
    from generator import presets
    from study import StudyConfig

    d = StudyConfig()
    study = sub.add_parser(
        "study", help="reproduce the paper: SSI modes of many drives vs tyre pressure"
    )
    study.add_argument("--wheel", choices=("fl", "fr", "rl", "rr"), default=d.wheel)
    study.add_argument(
        "--deflations", default="0,10,20,30,40", help="pressure losses in %%, comma-separated"
    )
    study.add_argument(
        "--seeds", type=whole_number(1), default=d.seeds, help="drives per deflation"
    )
    study.add_argument("--speed-kmh", type=float, default=d.speed_kmh)
    study.add_argument("--road", default=d.road_class, help="ISO 8608 road class A-H")
    study.add_argument("--duration-s", type=float, default=d.duration_s, help="drive length (s)")
    study.add_argument(
        "--workers",
        type=whole_number(1),
        default=_cores(),
        help="worker processes (default: all cores)",
    )
    study.add_argument("--report", default="study-report", help="output folder")
    study.add_argument("--preset", choices=sorted(presets.PRESETS), default=d.preset)
    study.add_argument("--noise", type=float, default=d.noise, help="noise std / channel RMS")
    study.add_argument("--fs", type=float, default=d.fs_hz, help="sample rate (Hz)")
    study.add_argument("--method", choices=METHODS, default=d.method, help="SSI-cov or SSI-data")
    study.add_argument(
        "--seed", type=whole_number(0), default=d.seed, help="master seed of the roads"
    )
    study.add_argument(
        "--sensitivity-durations",
        help="shorter record lengths (s) also analysed, for the sensitivity table "
        "(default: 30 and 60 s, those shorter than --duration-s)",
    )
    study.add_argument(
        "--stabilization-deflations",
        default="0,20,30",
        help="deflations (%%) whose stabilization diagrams are drawn",
    )


def _print_table(analysis: Analysis) -> None:
    head = (
        f"{'mode':10s} {'band':5s} {'f_hz':>8s} {'+-f_std':>8s} {'zeta':>7s} {'+-std':>6s} "
        f"{'energy_%':>9s} {'own_%':>7s}"
    )
    print(f"{head}   shape fl/fr/rl/rr")
    for mode in analysis.modes:
        shape = " ".join(f"{v:+.2f}" for v in mode.shape)
        label = (mode.label or "-") + ("*" if mode.merged else "")
        values = (
            f"{mode.f_hz:8.3f} {mode.f_std_hz:8.3f} {mode.zeta:7.3f} {mode.zeta_std:6.3f} "
            f"{mode.energy_pct:9.2f} {mode.energy_own_pct:7.2f}"
        )
        print(f"{label:10s} {mode.band:5s} {values}   {shape}")
    blank = f"{'':8s} {'':8s} {'':7s} {'':6s} {'':9s}"
    print(f"{'residual':10s} {'':5s} {blank} {analysis.residual_pct:7.2f}")
    print("+-f_std, +-std: standard deviations of f_hz and zeta (jackknife over 8 blocks)")
    print("own_%: the part of energy_% no other listed mode also reports; own_% + residual = 100")
    if any(m.merged for m in analysis.modes):
        print("* one identified mode for both wheels of an axle (near-degenerate pair)")
    axle = analysis.axle
    if axle is not None:
        hop = " ".join(
            f"{name} {'-' if m is None else f'{m.f_hz:.3f} Hz, zeta {m.zeta:.3f}'};"
            for name, m in (("front", axle.front), ("rear", axle.rear))
        )
        print(
            f"axle forces (wheel band): wheel hop {hop} front/rear balance "
            f"{axle.balance_db:+.2f} dB, side correlation front {axle.front_side:+.3f} "
            f"rear {axle.rear_side:+.3f}"
        )
    gains = analysis.identification.gains
    if gains is not None:
        values = " ".join(f"{c} {g:.3f}" for c, g in zip(CHANNELS, gains, strict=True))
        print(f"relative sensor gains (divided out): {values}")


def _ssi(args) -> int:
    if args.plot_dir:
        output_folder(args.plot_dir, "--plot-dir", ("stabilization.png", "mode_shapes.png"))
    recording = read_recording(
        args.recording, fs_hz=args.fs, sensor_highpass_hz=args.sensor_highpass_hz
    )
    for warning in recording.warnings:
        warn(recording.source, warning)
    acc, fs_hz, resampled = analysis_samples(recording)
    if resampled:
        warn(recording.source, resampled)
    try:
        analysis = analyse(acc, fs_hz, method=args.method, uncertainty=args.method == "cov")
    except IdentificationError as exc:
        raise IdentificationError(f"{recording.source}: {exc}") from None
    if args.plot_dir:
        folder = Path(args.plot_dir)
        plot_stabilization(analysis.identification, folder / "stabilization.png")
        body = [m for m in analysis.modes if m.band == "body"]
        plot_mode_shapes(
            body, folder / "mode_shapes.png", title=f"Body modes of {recording.source}"
        )
    gains = analysis.identification.gains
    if args.json:
        payload = {
            "fs": recording.fs_hz,
            "duration_s": recording.duration_s,
            "method": args.method,
            "modes": [mode.to_dict() for mode in analysis.modes],
            "energy_residual_pct": analysis.residual_pct,
            "axle": None if analysis.axle is None else analysis.axle.to_dict(),
            "gains": None if gains is None else dict(zip(CHANNELS, map(float, gains), strict=True)),
        }
        print(json.dumps(payload, indent=2))
    else:
        _print_table(analysis)
    return 0


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _numbers(text: str, option: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise UsageError(f"{option} takes comma-separated numbers, got {text!r}") from None


def _study(args) -> int:
    from tqdm import tqdm

    from common.workers import keep_freed_memory
    from study import (
        DEFAULT_SENSITIVITY_DURATIONS_S,
        FIGURES,
        StudyConfig,
        StudyError,
        format_summary,
        run_study,
    )

    keep_freed_memory()  # this process does the work with --workers 1

    try:
        config = StudyConfig(
            preset=args.preset,
            wheel=args.wheel,
            deflations_pct=_numbers(args.deflations, "--deflations"),
            seeds=args.seeds,
            speed_kmh=args.speed_kmh,
            road_class=args.road,
            duration_s=args.duration_s,
            sensitivity_durations_s=(
                tuple(t for t in DEFAULT_SENSITIVITY_DURATIONS_S if t < args.duration_s)
                if args.sensitivity_durations is None
                else _numbers(args.sensitivity_durations, "--sensitivity-durations")
            ),
            fs_hz=args.fs,
            noise=args.noise,
            method=args.method,
            seed=args.seed,
            stabilization_deflations_pct=_numbers(
                args.stabilization_deflations, "--stabilization-deflations"
            ),
            workers=args.workers,
        )
    except StudyError as exc:
        raise UsageError(str(exc)) from None
    output_folder(args.report, "--report", ("study.json", "summary.md", *FIGURES))
    total = config.seeds * len(config.deflations_pct)
    with tqdm(total=total, unit="drive", desc="study", file=sys.stderr) as bar:
        result = run_study(config, args.report, progress=bar.update)
    print(format_summary(result))
    print(f"wrote {args.report}/study.json and {len(result.figures)} figures", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    return {"ssi": _ssi, "study": _study}[args.command](args)


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, ERRORS))
