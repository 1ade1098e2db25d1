"""Tests of the paper-reproduction study (``python -m features study``, :mod:`study`)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from features.labels import LABELS
from generator import RoadSpec, presets, simulate_drives
from study import (
    ModelMode,
    StudyConfig,
    StudyError,
    mode_statistics,
    model_modes,
    run_study,
    sensitivity,
)
from tests.conftest import assert_one_line_error, run_cli, run_in_process

FIGURES = (
    "fig4_body_modes.png",
    "fig4_wheel_modes.png",
    "fig5_stabilization.png",
    "fig6_body_shapes.png",
    "fig6_body_shapes_3d.png",
    "fig7_modal_energy.png",
    "sensitivity.png",
)


def _strict_json(text: str) -> object:
    def reject(name: str) -> None:
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=reject)


@pytest.fixture(scope="module")
def small_report(tmp_path_factory):
    """A small study run through the command line: 2 deflations, 3 drives of 40 s."""
    folder = tmp_path_factory.mktemp("study")
    result = run_cli(
        "-m", "features", "study",
        "--deflations", "0,30", "--seeds", "3", "--duration-s", "40",
        "--sensitivity-durations", "30", "--stabilization-deflations", "0,30",
        "--workers", "2", "--report", str(folder),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return folder, result


def test_small_study_writes_valid_json(small_report):
    folder, result = small_report
    study = _strict_json((folder / "study.json").read_text())
    assert study["schema"] == "tyre-ssi-study/1"
    assert study["config"]["deflations_pct"] == [0.0, 30.0]
    assert [d["deflation_pct"] for d in study["deflations"]] == [0.0, 30.0]
    assert study["deflations"][1]["pressure_bar"] == pytest.approx(2.2 * 0.7)
    for row in study["deflations"]:
        assert set(row["model"]) == set(LABELS)
        assert set(row["ssi"]) == {"30", "40"}
        assert row["failed_analyses"] == {"30": 0, "40": 0}
        for label in LABELS:
            model = row["model"][label]
            assert model["f_hz"] > 0 and 0 < model["zeta"] < 1
            assert max(abs(v) for v in model["shape"].values()) == pytest.approx(1.0)
            ssi = row["ssi"]["40"][label]
            assert 0.0 <= ssi["detection_rate"] <= 1.0
            n = round(ssi["detection_rate"] * 3)
            assert ssi["f_hz"]["n"] == n
            if n:
                assert ssi["f_hz"]["mean"] > 0 and 0 < ssi["zeta"]["mean"] < 1
                assert 0 <= ssi["mac"]["mean"] <= 1 + 1e-12
    # The bounce mode is found in almost every drive and near the model's pole.
    bounce = study["deflations"][0]["ssi"]["40"]["bounce"]
    assert bounce["detection_rate"] >= 2 / 3
    assert bounce["f_hz"]["mean"] == pytest.approx(1.09, rel=0.1)
    assert {r["label"] for r in study["table2"]} == set(LABELS)
    assert set(study["sensitivity"]) == set(LABELS)
    assert "bounce" in result.stdout and "wheel_fl" in result.stdout


def test_small_study_writes_figures(small_report):
    folder, _ = small_report
    for name in FIGURES:
        data = (folder / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", name
        assert 10_000 < len(data) < 300_000, (name, len(data))
    assert not list(folder.glob(".*.tmp")), "temporary files left behind"


def test_model_frequency_of_deflated_wheel_falls_monotonically(tmp_path):
    config = StudyConfig(
        wheel="rr", deflations_pct=(0, 10, 20, 30, 40), seeds=2, duration_s=30,
        sensitivity_durations_s=(), stabilization_deflations_pct=(),
    )  # fmt: skip
    result = run_study(config, tmp_path)  # no stabilization cases: no diagrams, no error
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted(
        name for name in FIGURES if name != "fig5_stabilization.png"
    )
    study = result.summary
    rows = study["deflations"]
    f = np.array([row["model"]["wheel_rr"]["f_hz"] for row in rows])
    assert np.all(np.diff(f) < 0), f
    assert f[-1] < 0.9 * f[0]  # 40 % loss: about -14 % (MF law, stiffness -28 %)
    for label in ("bounce", "pitch", "roll", "wheel_fl", "wheel_fr", "wheel_rl"):
        other = np.array([row["model"][label]["f_hz"] for row in rows])
        assert np.ptp(other) / other[0] < 0.01, label
    assert study["sensitivity"]["wheel_rr"]["f_hz"]["model_change_per_10pct"] < -0.3


def test_model_energy_adds_up_and_matches_simulated_variance():
    car = presets.paper()
    road = RoadSpec(road_class="B", speed_kmh=40.0)
    modes = model_modes(car, road, fs_hz=200.0, duration_s=60.0, noise=0.0)
    # Modes plus the small direct feedthrough make up all the energy.
    assert 99.0 < sum(m.energy_pct for m in modes.values()) < 100.5
    # The symmetric car's localised wheel-hop pair shares its energy equally.
    assert modes["wheel_fl"].energy_pct == pytest.approx(modes["wheel_fr"].energy_pct, rel=1e-6)
    assert modes["roll"].energy_by_corner == pytest.approx(modes["roll"].energy_by_corner[0])
    # Summed modal variances against the corner variances of simulated drives.
    modal = sum(m.rms_mps2**2 for m in modes.values())
    drives = simulate_drives(car, 32, road=road, duration_s=60.0, seed=5)
    simulated = np.mean([d.acc.var(axis=0).sum() for d in drives])
    assert modal == pytest.approx(simulated, rel=0.05)


def test_results_do_not_depend_on_the_number_of_workers():
    base = dict(
        deflations_pct=(0, 20), seeds=2, duration_s=30, sensitivity_durations_s=(),
        stabilization_deflations_pct=(),
    )  # fmt: skip
    one = run_study(StudyConfig(workers=1, **base)).summary
    two = run_study(StudyConfig(workers=2, **base)).summary
    assert one["deflations"] == two["deflations"]
    assert one["sensitivity"] == two["sensitivity"]


def _model(f_hz: float) -> ModelMode:
    shape = np.array([1.0, 1.0, -0.8, -0.8])
    return ModelMode(f_hz, f_hz, 0.2, shape, np.full(4, 2.5), 0.3)


def test_mode_statistics_align_shapes_and_count_detections():
    model = _model(1.3)
    found = [
        {"f_hz": 1.2, "zeta": 0.2, "shape": [-1.0, -1.0, 0.8, 0.8], "energy_pct": 10.0,
         "energy_by_corner": [2.5] * 4, "rms_mps2": 0.3, "merged": False},
        {"f_hz": 1.4, "zeta": 0.3, "shape": [0.5, 0.5, -0.4, -0.4], "energy_pct": 12.0,
         "energy_by_corner": [3.0] * 4, "rms_mps2": 0.4, "merged": True},
    ]  # fmt: skip
    st = mode_statistics(found, 4, model, "fl")
    assert st["detection_rate"] == 0.5
    assert st["merged_rate"] == 0.5
    assert st["f_hz"]["mean"] == pytest.approx(1.3)
    assert st["f_hz"]["std"] == pytest.approx(math.sqrt(0.02))
    # Sign flips and scale do not matter: both shapes are the model's.
    assert st["mac"]["mean"] == pytest.approx(1.0)
    assert st["shape"]["rl"]["mean"] == pytest.approx(-0.8)
    assert st["shape"]["rl"]["std"] == pytest.approx(0.0, abs=1e-12)
    assert st["energy_by_corner"]["fl"]["mean"] == pytest.approx(2.75)
    assert st["corner_share"]["mean"] == pytest.approx(1 / math.sqrt(2 + 2 * 0.64))
    assert mode_statistics([], 4, model, "fl")["f_hz"]["mean"] is None


def test_sensitivity_is_model_slope_over_pooled_std():
    config = StudyConfig(
        deflations_pct=(0, 10, 20), seeds=3, duration_s=30, sensitivity_durations_s=(),
        stabilization_deflations_pct=(),
    )  # fmt: skip
    slope = -0.05  # Hz per 10 %
    models = {d: {lab: _model(10.0 + slope * d / 10) for lab in LABELS} for d in (0, 10, 20)}
    scatter = (-0.1, 0.0, 0.1)  # sample std 0.1 about every deflation's mean
    per_drive = {
        d: {30.0: [{"bounce": {"f_hz": 10.0 + 2 * slope * d / 10 + e, "zeta": 0.2,
                               "energy_pct": 5.0, "rms_mps2": 0.3, "shape": [1, 1, -1, -1]}}
                     for e in scatter]}
        for d in (0, 10, 20)
    }  # fmt: skip
    table = sensitivity(config, models, per_drive)
    entry = table["bounce"]["f_hz"]
    assert entry["model_change_per_10pct"] == pytest.approx(slope)
    assert entry["model_change_per_10pct_rel"] == pytest.approx(100 * slope / 10.0)
    assert entry["ssi_change_per_10pct"] == pytest.approx(2 * slope)
    by = entry["by_duration"]["30"]
    assert by["std"] == pytest.approx(0.1)
    assert by["ratio"] == pytest.approx(0.5)
    assert by["detectable_deflation_pct"] == pytest.approx(40.0)
    assert by["detection_rate"] == 1.0
    assert table["pitch"]["f_hz"]["by_duration"]["30"]["detection_rate"] == 0.0


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--seeds", "1"), "seeds"),
        (("--deflations", "0,abc"), "--deflations"),
        (("--deflations", "20,10"), "ascending"),
        (("--wheel", "xx"), "--wheel"),
        (("--road", "Q"), "road_class"),
        (("--duration-s", "10"), "duration"),
        (("--sensitivity-durations", "500"), "sensitivity duration"),
        (("--workers", "0"), "workers"),
        (("--fs", "50"), "fs must exceed"),
    ],
)
def test_bad_arguments_give_one_line_errors(args, fragment):
    result = run_in_process("-m", "features", "study", *args)
    assert result.returncode == 2
    assert_one_line_error(result, fragment)


def test_config_rejects_deflations_out_of_range():
    with pytest.raises(StudyError, match=r"\[0, 100\)"):
        StudyConfig(deflations_pct=(0, 100))
