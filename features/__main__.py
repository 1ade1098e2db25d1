"""Command line of the identification: ``python -m features ssi drive.csv ...``."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path

from features.analysis import Analysis, analyse
from features.cli_support import ArgumentParser, run_main
from features.errors import FeaturesError
from features.plots import plot_mode_shapes
from features.recording import read_recording
from features.ssi import METHODS
from features.stabilization import plot_stabilization

PROG = "python -m features"


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description="Output-only modal identification (SSI).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    ssi = sub.add_parser("ssi", help="identify the modes of a recording")
    ssi.add_argument("recording", help="recording CSV (time,fl,fr,rl,rr), .csv or .csv.gz")
    ssi.add_argument("--method", choices=METHODS, default="cov", help="SSI-cov or SSI-data")
    ssi.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ssi.add_argument("--plot-dir", help="write stabilization.png and mode_shapes.png here")
    return parser


def _print_table(analysis: Analysis) -> None:
    print(
        f"{'mode':10s} {'band':5s} {'f_hz':>8s} {'zeta':>7s} {'energy_%':>9s}   shape fl/fr/rl/rr"
    )
    for mode in analysis.modes:
        shape = " ".join(f"{v:+.2f}" for v in mode.shape)
        label = (mode.label or "-") + ("*" if mode.merged else "")
        values = f"{mode.f_hz:8.3f} {mode.zeta:7.3f} {mode.energy_pct:9.2f}"
        print(f"{label:10s} {mode.band:5s} {values}   {shape}")
    print(f"{'residual':10s} {'':5s} {'':8s} {'':7s} {analysis.residual_pct:9.2f}")
    if any(m.merged for m in analysis.modes):
        print("* one identified mode for both wheels of an axle (near-degenerate pair)")


def _ssi(args) -> int:
    recording = read_recording(args.recording)
    analysis = analyse(recording.acc, recording.fs_hz, method=args.method)
    if args.plot_dir:
        folder = Path(args.plot_dir)
        plot_stabilization(analysis.identification, folder / "stabilization.png")
        body = [m for m in analysis.modes if m.band == "body"]
        plot_mode_shapes(
            body, folder / "mode_shapes.png", title=f"Body modes of {recording.source}"
        )
    if args.json:
        payload = {
            "fs": recording.fs_hz,
            "duration_s": recording.duration_s,
            "method": args.method,
            "modes": [mode.to_dict() for mode in analysis.modes],
            "energy_residual_pct": analysis.residual_pct,
        }
        print(json.dumps(payload, indent=2))
    else:
        _print_table(analysis)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = _parser().parse_args(argv)
    return {"ssi": _ssi}[args.command](args)


if __name__ == "__main__":
    sys.exit(run_main(PROG, main, None, (FeaturesError, OSError)))
