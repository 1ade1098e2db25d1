"""Accuracy of the SSI features on simulated drives of the ``paper`` vehicle.

For every seed and record length a drive is simulated (ISO 8608 class B road,
40 km/h, 200 Hz, 1 % sensor noise) and analysed with
:func:`features.analysis.analyse`, the pipeline the models use: a mode is
*found* when a mode with its label is identified. Frequencies and damping ratios
are compared with the model's damped poles (``f_hz = |lambda| / 2 pi``,
:func:`generator.modal_analysis`), body-mode shapes by MAC. The rows
``front_axle`` and ``rear_axle`` are the single-channel SSI modes of the axle
forces (:mod:`features.axle`), compared with the front and rear wheel-hop poles.

``--inputs independent`` replaces the road by four independent white road
velocities (same level, no left/right coherence, no front/rear delay): the
input output-only SSI assumes. The difference between the two runs is the bias
that a real road's coloured input causes (see docs/ssi-accuracy.md).
``--body-block-rows-s`` and ``--body-lag-offset-s`` identify bounce and pitch with
other block rows or skipped lags than :data:`features.preprocess.BODY`'s (orders
2 up to what the block rows allow). ``--sensor-highpass-hz`` gives the road drives
AC-coupled sensors (a first-order high-pass, like the paper's piezoelectric ones
near 0.5 Hz; :class:`generator.SensorSpec`); with ``--undo-ac-coupling`` the
analysis first divides it out (:func:`features.preprocess.undo_ac_coupling`, what
``--sensor-highpass-hz`` does to a CSV file in ``python -m features ssi`` and
``evaluate.py --csv``).

    python benchmarks/ssi_accuracy.py [--seeds 100] [--first-seed 0] [--durations 120 60 30]
        [--inputs road] [--speed-kmh 40] [--body-block-rows-s 0.8] [--body-lag-offset-s 0]
        [--sensor-highpass-hz 0 [--undo-ac-coupling]]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
from _common import median_seconds  # noqa: F401  (pins BLAS threads before numpy)

from features.analysis import analyse
from features.preprocess import BODY, DEFAULT_BANDS, undo_ac_coupling
from features.stabilization import mac
from generator import RoadSpec, modes_by_label, presets, simulate_drive
from generator.model import state_space
from generator.road import track_weights, unit_phasors
from generator.simulate import transfer_function

LABELS = ("bounce", "pitch", "roll", "wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")
AXLES = {"front_axle": "wheel_fl", "rear_axle": "wheel_rl"}
"""Single-channel axle-force modes (:mod:`features.axle`) and the model pole they track
(the healthy car's pairs are degenerate; the shape column stays empty)."""
FS = 200.0


def independent_inputs_drive(seed: int, duration_s: float, speed_kmh: float) -> np.ndarray:
    """Body accelerations under four independent white road velocities (1 % noise)."""
    params = presets.paper()
    n = round(duration_s * FS)
    f = np.fft.rfftfreq(n, 1 / FS)
    h = transfer_function(state_space(params, inputs="road_disp"), f)
    road = RoadSpec(speed_kmh=speed_kmh)
    amp = np.abs(track_weights(road, n, FS, params.wheelbase_m, 1.4)[:, 0, 0])
    rng = np.random.default_rng(seed)
    spectra = amp[None] * unit_phasors(rng, (4, f.size))
    acc = np.fft.irfft(np.einsum("fpm,mf->pf", h, spectra), n=n).T
    return acc + rng.standard_normal(acc.shape) * 0.01 * acc.std(axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument(
        "--first-seed", type=int, default=0, help="road seeds first-seed ... first-seed + seeds - 1"
    )
    parser.add_argument("--durations", type=float, nargs="+", default=[120.0, 60.0, 30.0])
    parser.add_argument("--inputs", choices=("road", "independent"), default="road")
    parser.add_argument("--method", choices=("cov", "data"), default="cov")
    parser.add_argument("--speed-kmh", type=float, default=40.0)
    parser.add_argument("--body-block-rows-s", type=float, default=BODY.block_rows_s)
    parser.add_argument("--body-lag-offset-s", type=float, default=BODY.lag_offset_s)
    parser.add_argument("--sensor-highpass-hz", type=float, default=0.0)
    parser.add_argument("--undo-ac-coupling", action="store_true")
    args = parser.parse_args()
    if args.sensor_highpass_hz and args.inputs != "road":
        parser.error("--sensor-highpass-hz needs --inputs road")
    if args.undo_ac_coupling and not args.sensor_highpass_hz:
        parser.error("--undo-ac-coupling needs --sensor-highpass-hz")
    rows = round(args.body_block_rows_s * BODY.fs_hz)  # as Band.block_rows()
    body = replace(
        BODY,
        block_rows_s=args.body_block_rows_s,
        lag_offset_s=args.body_lag_offset_s,
        orders=tuple(range(2, 2 * rows - 1, 2)),  # up to (i - 1) * 2 channels
    )
    bands = (body, *(b for b in DEFAULT_BANDS if b is not BODY))
    ref = modes_by_label(presets.paper())
    setup = f"{args.inputs} inputs, {args.speed_kmh:g} km/h, class B, 200 Hz, 1 % noise"
    if args.sensor_highpass_hz:
        setup += f", sensors AC-coupled at {args.sensor_highpass_hz:g} Hz"
        setup += " (divided out)" if args.undo_ac_coupling else ""
    print(f"SSI-{args.method}, paper preset, {setup}, body block rows {body.block_rows_s:g} s")
    print("errors: median absolute (signed) relative error vs the model's damped poles")
    for duration in args.durations:
        rows = {label: [] for label in (*LABELS, *AXLES)}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            if args.inputs == "road":
                acc = simulate_drive(
                    presets.paper(),
                    speed_kmh=args.speed_kmh,
                    duration_s=duration,
                    noise=0.01,
                    highpass_hz=args.sensor_highpass_hz,
                    seed=seed,
                ).acc
                if args.undo_ac_coupling:
                    acc = undo_ac_coupling(acc, FS, args.sensor_highpass_hz)
            else:
                acc = independent_inputs_drive(seed, duration, args.speed_kmh)
            analysis = analyse(acc, FS, method=args.method, bands=bands)
            for label, mode in analysis.by_label().items():
                r = ref[label]
                shape = np.array(list(r.shape.values()))
                rows[label].append(
                    (mode.f_hz / r.f_hz - 1, mode.zeta / r.zeta - 1, mac(mode.shape, shape))
                )
            for name, mode in (
                ("front_axle", analysis.axle.front),
                ("rear_axle", analysis.axle.rear),
            ):
                if mode is not None:
                    r = ref[AXLES[name]]
                    rows[name].append((mode.f_hz / r.f_hz - 1, mode.zeta / r.zeta - 1, np.nan))
        print(f"\n{duration:g} s records, {args.seeds} drives")
        print(f"{'mode':10s} {'found':>6s} {'freq error':>18s} {'damping error':>18s} {'MAC':>6s}")
        for label in rows:
            v = np.array(rows[label])
            if v.size == 0:
                print(f"{label:10s} {0:6.0%}")
                continue
            df, dz = v[:, 0] * 100, v[:, 1] * 100
            print(
                f"{label:10s} {len(v) / args.seeds:6.0%} "
                f"{np.median(np.abs(df)):7.2f}% ({np.median(df):+6.2f}%) "
                f"{np.median(np.abs(dz)):7.1f}% ({np.median(dz):+6.1f}%) {np.median(v[:, 2]):6.3f}"
            )


if __name__ == "__main__":
    main()
