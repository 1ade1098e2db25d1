"""Classifier, baseline, checkpoints, train.py and evaluate.py."""

import copy
import dataclasses
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import assert_one_line_error, run_cli, run_in_process
from sklearn.base import clone

from features.vector import SCHEMA, FeatureSchema
from generator.dataset import DatasetConfig, generate, save
from generator.scenario import FAULT_CLASSES, ScenarioRanges
from models.baseline import ThresholdBaseline
from models.checkpoint import (
    CheckpointError,
    load_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from models.classifier import (
    Standardiser,
    TyreFaultClassifier,
    _fault_log_odds,
    declared_deflation,
)
from models.config import TrainedSetup
from models.metrics import alarm_threshold, confirmed_warnings, operating_points, scores


def _synthetic(n=1000, seed=0):
    """Features with a planted signal: the faulty wheel's hop frequency drops."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 1.0, (n, len(SCHEMA.names)))
    label = rng.integers(0, 5, n)
    deflation = np.where(label > 0, rng.uniform(10, 50, n), 0.0)
    for k, wheel in enumerate(("fl", "fr", "rl", "rr")):
        col = SCHEMA.index(f"wheel_{wheel}.f_hz")
        x[:, col] = 10.7 + rng.normal(0, 0.05, n) - np.where(label == k + 1, 0.035 * deflation, 0)
    return x, np.column_stack([label, deflation])


def easy_ranges() -> ScenarioRanges:
    """Noise off, 40 % deflations, one speed and road."""
    return ScenarioRanges(
        deflation_pct=(40.0, 40.0),
        noise=(0.0, 0.0),
        speed_kmh=(40.0, 40.0),
        road_classes=("B",),
        payload_kg=(0.0, 0.0),
        gain_error_pct=0.0,
    )


@pytest.fixture(scope="module")
def easy_split():
    """A small, easy split of :func:`easy_ranges`."""
    ranges = easy_ranges()
    train = generate(
        DatasetConfig(episodes=150, seed=11, duration_s=40.0, ranges=ranges), workers=2
    )
    test = generate(DatasetConfig(episodes=60, seed=12, duration_s=40.0, ranges=ranges), workers=2)
    return train, test


def _xy(arrays):
    return arrays["features"], np.column_stack([arrays["label"], arrays["deflation_pct"]])


PLANTED_EPOCHS = 100  # test accuracy about 0.97, deflation MAE about 3.8 pp


@pytest.fixture(scope="module")
def planted_model():
    """The classifier fitted on :func:`_synthetic` (seed 3)."""
    x, y = _synthetic()
    return TyreFaultClassifier(max_epochs=PLANTED_EPOCHS, seed=3).fit(x, y)


def test_classifier_learns_a_planted_signal_and_is_reproducible(planted_model):
    x, y = _synthetic()
    xt, yt = _synthetic(seed=1)
    a = planted_model
    torch.manual_seed(123)  # the caller's global generator does not enter the training
    b = TyreFaultClassifier(max_epochs=PLANTED_EPOCHS, seed=3).fit(x, y)
    c = TyreFaultClassifier(max_epochs=PLANTED_EPOCHS, seed=4).fit(x, y)
    assert np.mean(a.predict(xt) == yt[:, 0]) > 0.9
    np.testing.assert_array_equal(a.predict_proba(xt), b.predict_proba(xt))
    assert not np.array_equal(a.predict_proba(xt), c.predict_proba(xt))
    faulty = (yt[:, 0] > 0) & (a.predict(xt) == yt[:, 0])
    assert np.mean(np.abs(a.predict_deflation(xt)[faulty] - yt[faulty, 1])) < 5.0
    proba = a.predict_proba(xt)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=1e-5)


def test_classifier_is_a_scikit_learn_estimator():
    model = TyreFaultClassifier(width=32, max_epochs=3)
    assert model.get_params()["width"] == 32 and model.get_params()["depth"] == 3
    twin = clone(model).set_params(depth=1, seed=5)
    assert (twin.depth, twin.seed, twin.width) == (1, 5, 32)
    assert model.depth == 3  # clone copies, set_params changes the clone only
    x, y = _synthetic(n=200)
    twin.fit(x, y)
    assert len(twin.net_.body) == 3  # one Linear-GELU-Dropout layer
    with pytest.raises(ValueError, match="colour"):
        model.set_params(colour=1)


@pytest.mark.parametrize(
    ("labels", "confirm", "warnings"),
    [
        ([0, 2, 0, 3], 1, [(1, 2), (3, 3)]),
        ([0, 2, 3, 3, 3, 3, 0, 1, 1], 2, [(3, 3), (5, 3), (8, 1)]),
        ([2, 0, 2, 4, 2], 2, []),
        ([1, 1, 2, 2, 2], 3, [(4, 2)]),
        ([0, 0, 0], 1, []),
    ],
)
def test_a_warning_needs_consecutive_windows_naming_the_same_wheel(labels, confirm, warnings):
    assert confirmed_warnings(np.array(labels), confirm) == warnings


def test_a_warning_rule_needs_at_least_one_window():
    with pytest.raises(ValueError, match="confirm"):
        confirmed_warnings(np.array([1, 1]), 0)


@pytest.mark.parametrize(
    ("n", "budget", "alarms"),
    [(200, 0.01, 2), (100, 0.01, 1), (205, 0.01, 2), (181, 0.02, 3), (50, 0.0, 0), (100, 0.29, 29)],
)
def test_alarm_threshold_lets_the_budget_of_healthy_drives_alarm(n, budget, alarms):
    scores_ = np.random.default_rng(n).random(n)
    assert np.sum(scores_ > alarm_threshold(scores_, budget)) == alarms


def test_classifier_threshold_spends_its_false_alarm_budget_on_validation():
    x, y = _synthetic(n=1200)
    xv, yv = _synthetic(n=1000, seed=4)
    model = TyreFaultClassifier(max_epochs=3, false_alarm_budget=0.02).fit(x, y, xv, yv)
    healthy = yv[:, 0] == 0
    assert np.sum(model.predict(xv[healthy]) > 0) == int(0.02 * healthy.sum())


def test_calibrate_sets_the_threshold_on_the_given_healthy_drives():
    x, y = _synthetic(n=1200)
    xv, yv = _synthetic(n=300, seed=4)
    model = TyreFaultClassifier(max_epochs=3, false_alarm_budget=0.01).fit(x, y, xv, yv)
    xc, yc = _synthetic(n=3000, seed=5)
    healthy = xc[yc[:, 0] == 0]
    model.calibrate(healthy)
    assert np.sum(model.predict(healthy) > 0) == int(0.01 * len(healthy))
    with pytest.raises(ValueError, match="at least one healthy drive"):
        model.calibrate(healthy[:0])


def test_no_healthy_validation_drive_warns_and_falls_back_to_the_argmax():
    x, y = _synthetic(n=300)
    faulty = y[:, 0] > 0
    with pytest.warns(UserWarning, match="no healthy drive"):
        model = TyreFaultClassifier(max_epochs=2).fit(x, y, X_val=x[faulty], y_val=y[faulty])
    assert model.alarm_threshold_ is None
    np.testing.assert_array_equal(model.predict(x), np.argmax(model.predict_proba(x), axis=1))


def test_baseline_finds_the_planted_signal():
    x, y = _synthetic()
    xt, yt = _synthetic(seed=1)
    base = ThresholdBaseline().fit(x, y)
    assert np.mean(base.predict(xt)[yt[:, 0] > 0] == yt[yt[:, 0] > 0, 0]) > 0.8
    proba = base.predict_proba(xt)
    assert proba.shape == (len(xt), 5)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(np.argmax(proba, axis=1), base.predict(xt))
    odds = (proba[:, 0] > 1e-9) & (proba[:, 0] < 1 - 1e-9)  # beyond, the probability rounds
    assert odds.sum() > 100
    p_none = proba[odds, 0]
    np.testing.assert_allclose(base.fault_score(xt)[odds], np.log((1 - p_none) / p_none))


def test_classifier_learns_on_an_easy_simulated_split(easy_split):
    train, test = easy_split
    model = TyreFaultClassifier(max_epochs=150, seed=0).fit(*_xy(train))
    x, y = _xy(test)
    accuracy = np.mean(model.predict(x) == y[:, 0])
    assert accuracy > 0.6  # chance is 0.2 (five classes)


def test_checkpoint_round_trip_predicts_identically(tmp_path):
    x, y = _synthetic()
    model = TyreFaultClassifier(max_epochs=5, seed=0).fit(x, y)
    save_checkpoint(model, tmp_path / "m.pt", config={"duration_s": 60.0}, metrics={"f1": 1.0})
    payload = torch.load(tmp_path / "m.pt", weights_only=True)
    for key in (
        "state_dict",
        "standardiser",
        "feature_schema",
        "classes",
        "config",
        "metrics",
        "project_version",
        "hyperparameters",
    ):
        assert key in payload
    back = load_checkpoint(tmp_path / "m.pt")
    np.testing.assert_array_equal(back.predict_proba(x), model.predict_proba(x))
    np.testing.assert_array_equal(back.predict_deflation(x), model.predict_deflation(x))


def test_bad_checkpoints_are_refused(tmp_path):
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(CheckpointError, match="is a directory"):
        load_checkpoint(tmp_path)
    (tmp_path / "junk.pt").write_bytes(b"\x00garbage" * 10)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a checkpoint of this project"):
        load_checkpoint(tmp_path / "foreign.pt")
    x, y = _synthetic(n=100)
    model = TyreFaultClassifier(max_epochs=2).fit(x, y)
    save_checkpoint(model, tmp_path / "m.pt")
    other = FeatureSchema(version="ssi-modes/0", names=SCHEMA.names[:-1])
    with pytest.raises(CheckpointError, match="feature schema") as refused:
        load_checkpoint(tmp_path / "m.pt", schema=other)
    assert "damaged" not in str(refused.value)  # a sound checkpoint of other features
    good = torch.load(tmp_path / "m.pt", weights_only=True)
    damaged = [
        ({k: v for k, v in good.items() if k != "standardiser"}, "missing standardiser"),
        ({**good, "hyperparameters": {**good["hyperparameters"], "colour": 1}}, "colour"),
        ({**good, "hyperparameters": {**good["hyperparameters"], "width": -3}}, "damaged"),
        ({**good, "alarm_threshold": "high"}, "alarm_threshold"),
        ({**good, "classes": ["ok", "flat"]}, r"classes \['ok', 'flat'\] are not"),
        ({**good, "config": "x"}, r"config is not a mapping"),
        (
            {**good, "standardiser": {**good["standardiser"], "mean": torch.zeros(10)}},
            r"the standardiser's mean has shape \(10,\)",
        ),
    ]
    for k, (payload, message) in enumerate(damaged):
        torch.save(payload, tmp_path / f"d{k}.pt")
        with pytest.raises(CheckpointError, match=message):
            load_checkpoint(tmp_path / f"d{k}.pt")


def test_fault_score_is_the_log_odds_of_a_fault_and_does_not_saturate(planted_model):
    x, _ = _synthetic()
    model = copy.deepcopy(planted_model)  # its alarm threshold is set below
    proba = model.predict_proba(x).astype(np.float64)
    score = model.fault_score(x)
    moderate = (proba[:, 0] > 0.01) & (proba[:, 0] < 0.99)  # float32 p: 6e-8 / (p (1 - p))
    assert moderate.sum() > 20
    np.testing.assert_allclose(
        score[moderate], np.log((1 - proba[moderate, 0]) / proba[moderate, 0]), atol=1e-4
    )
    # Where 1 - p(none) has rounded to exactly 1 in single precision, the log-odds still
    # rank the drives; a threshold among them alarms on the budget's share.
    saturated = 1.0 - model.predict_proba(x)[:, 0] == 1.0
    assert saturated.sum() > 10
    assert np.unique(score[saturated]).size == saturated.sum()
    model.alarm_threshold_ = alarm_threshold(score[saturated], 0.5)
    assert np.sum(model.predict(x[saturated]) > 0) == saturated.sum() // 2


def test_an_older_checkpoint_threshold_on_1_minus_p_none_is_converted(tmp_path):
    x, y = _synthetic(n=300)
    model = TyreFaultClassifier(max_epochs=3, seed=0).fit(x, y)
    save_checkpoint(model, tmp_path / "m.pt")
    payload = torch.load(tmp_path / "m.pt", weights_only=True)
    del payload["alarm_score"]
    payload["alarm_threshold"] = 0.9
    torch.save(payload, tmp_path / "old.pt")
    assert load_checkpoint(tmp_path / "old.pt").alarm_threshold_ == pytest.approx(np.log(9.0))


def test_predicting_before_fit_or_with_other_features_is_refused():
    from sklearn.exceptions import NotFittedError

    x, y = _synthetic(n=200)
    for estimator in (TyreFaultClassifier(max_epochs=2), ThresholdBaseline()):
        with pytest.raises(NotFittedError):
            estimator.predict(x)
        estimator.fit(x, y)
        with pytest.raises(ValueError, match=f"takes {len(SCHEMA.names)} features"):
            estimator.predict(x[:, :-1])
    assert clone(ThresholdBaseline()).get_params() == {}


def test_classes_are_the_labels_predict_returns(tmp_path):
    # scikit-learn's convention: predict returns values of classes_, and the columns of
    # predict_proba follow classes_ (what cross_val_predict and the metrics' displays
    # rely on). Without an alarm threshold the prediction is the most probable class.
    x, y = _synthetic(n=300)
    for estimator in (TyreFaultClassifier(max_epochs=20), ThresholdBaseline()):
        estimator.fit(x, y)
        np.testing.assert_array_equal(estimator.classes_, np.arange(5))
        assert set(estimator.predict(x)) <= set(estimator.classes_)
    model = TyreFaultClassifier(max_epochs=20, false_alarm_budget=None).fit(x, y)
    best = model.classes_[np.argmax(model.predict_proba(x), axis=1)]
    np.testing.assert_array_equal(model.predict(x), best)
    save_checkpoint(model, tmp_path / "m.pt")
    np.testing.assert_array_equal(load_checkpoint(tmp_path / "m.pt").classes_, np.arange(5))
    assert torch.load(tmp_path / "m.pt", weights_only=True)["classes"] == list(FAULT_CLASSES)


def test_the_standardiser_learns_from_the_training_rows_only():
    x, y = _synthetic(n=400)
    xv, yv = _synthetic(n=200, seed=4)
    model = TyreFaultClassifier(max_epochs=2).fit(x, y, xv + 100.0, yv)
    np.testing.assert_allclose(model.standardiser_.mean_, x.mean(axis=0), atol=1e-12)


def test_the_best_epochs_weights_are_restored():
    x, y = _synthetic(n=600)
    xv, yv = _synthetic(n=300, seed=4)
    model = TyreFaultClassifier(max_epochs=300, patience=5, class_balance=False, lr=3e-3)
    model.fit(x, y, xv, yv)
    losses = [h["val_loss"] for h in model.history_]
    assert len(losses) == model.best_epoch_ + 6  # stopped 5 epochs after the best
    assert losses[model.best_epoch_] == min(losses) < losses[-1]
    xt = torch.from_numpy(model.standardiser_.transform(xv))
    with torch.no_grad():
        logits, defl = model.net_(xt)
        label = torch.from_numpy(yv[:, 0].astype(np.int64))
        target = torch.from_numpy(yv[:, 1].astype(np.float32))
        now = float(model._loss(logits, defl, label, target, None))
    assert now == pytest.approx(losses[model.best_epoch_], rel=1e-5)


def test_scores_against_scikit_learn_and_hand_counts():
    from sklearn.metrics import confusion_matrix, f1_score

    rng = np.random.default_rng(7)
    label = rng.integers(0, 5, 300)
    predicted = np.where(rng.random(300) < 0.6, label, rng.integers(0, 5, 300))
    deflation = np.where(label > 0, rng.uniform(10, 50, 300), 0.0)
    estimate = deflation + rng.normal(0, 3, 300) + np.where(predicted != label, 40.0, 0.0)
    wheels = rng.uniform(0, 60, (300, 4))  # every wheel's estimate; the true wheel's counts
    wheels[np.arange(300), np.maximum(label, 1) - 1] = deflation + 2.0
    s = scores(label, deflation, predicted, estimate, wheels)
    assert s["deflation_mae_true_wheel_pct"] == pytest.approx(2.0)
    assert s["macro_f1"] == pytest.approx(f1_score(label, predicted, average="macro"))
    assert s["confusion_matrix"] == confusion_matrix(label, predicted).tolist()
    healthy, faulty = label == 0, label > 0
    assert s["false_alarm_rate"] == np.count_nonzero(predicted[healthy]) / healthy.sum()
    assert s["detection_rate"] == np.count_nonzero(predicted[faulty]) / faulty.sum()
    right = faulty & (predicted == label)  # the misplaced faults' +40 pp must not count
    assert s["deflation_mae_pct"] == pytest.approx(np.abs(estimate - deflation)[right].mean())
    assert s["deflation_mae_pct"] < 5


def test_operating_points_against_roc_curve_and_by_hand():
    from sklearn.metrics import roc_curve

    from models.metrics import FALSE_ALARM_BUDGETS, operating_points

    # 100 healthy scores 0.00 ... 0.99; faults at 0.97, 0.985 (on no healthy score) and 0.5.
    label = np.array([0] * 100 + [1, 2, 3])
    deflation = np.array([0.0] * 100 + [15.0, 25.0, 45.0])
    score = np.concatenate([np.arange(100) / 100, [0.97, 0.985, 0.5]])
    points = operating_points(label, deflation, score)
    assert [p["false_alarm_budget"] for p in points] == list(FALSE_ALARM_BUDGETS)
    two = points[0]  # 2 % of 100: the threshold is 0.97 and a score must exceed it
    assert two["threshold"] == pytest.approx(0.97)
    assert two["false_alarm_rate"] == pytest.approx(0.02)
    assert two["detection_rate"] == pytest.approx(1 / 3)  # 0.985 only; 0.97 is not above
    assert two["bins_detection_rate"] == [0.0, 1.0, None, 0.0]
    fpr, tpr, _ = roc_curve(label > 0, score)
    for point in points:
        best = tpr[fpr <= point["false_alarm_budget"] + 1e-12].max()
        assert point["detection_rate"] == pytest.approx(best)


def test_a_baseline_of_other_features_is_refused(tmp_path):
    x, y = _synthetic(n=200)
    ThresholdBaseline().fit(x, y).save(tmp_path / "baseline.json")
    assert ThresholdBaseline.load(tmp_path / "baseline.json").threshold_ is not None
    other = FeatureSchema(version="ssi-modes/0", names=SCHEMA.names[:-1])
    with pytest.raises(CheckpointError, match=f"fitted on feature schema {SCHEMA.version}"):
        ThresholdBaseline.load(tmp_path / "baseline.json", schema=other)
    data = json.loads((tmp_path / "baseline.json").read_text())
    data["feature_schema"]["version"] = "ssi-modes/3"
    (tmp_path / "old.json").write_text(json.dumps(data))
    with pytest.raises(CheckpointError, match=r"rerun train\.py"):
        ThresholdBaseline.load(tmp_path / "old.json")
    data = json.loads((tmp_path / "baseline.json").read_text())
    (tmp_path / "empty.json").write_text(json.dumps({**data, "reference": {}}))
    with pytest.raises(CheckpointError, match=r"not a baseline file.*wheel_fl\.f_hz"):
        ThresholdBaseline.load(tmp_path / "empty.json")


def test_metrics_bins_and_false_alarms():
    label = np.array([0, 0, 1, 2, 3, 4, 1])
    deflation = np.array([0, 0, 15, 25, 35, 45, 12.0])
    predicted = np.array([0, 1, 1, 2, 0, 3, 1])
    s = scores(label, deflation, predicted, deflation + 1)
    assert s["false_alarm_rate"] == 0.5
    assert s["bins"][0]["n"] == 2 and s["bins"][0]["localisation_accuracy"] == 1.0
    assert s["bins"][2]["detection_rate"] == 0.0
    assert s["bins"][3]["detection_rate"] == 1.0 and s["bins"][3]["localisation_accuracy"] == 0.0
    assert s["deflation_mae_pct"] == pytest.approx(1.0)


def test_macro_f1_counts_a_class_absent_from_the_split_as_zero_without_warning():
    label, predicted = np.array([0, 0, 1, 1]), np.array([0, 0, 1, 1])  # no fr, rl, rr
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = scores(label, np.array([0, 0, 20.0, 30.0]), predicted, np.zeros(4))
    assert s["accuracy"] == 1.0
    assert s["macro_f1"] == pytest.approx(2 / 5)


def test_shuffle_groups_cover_every_feature_once():
    from models.scorecard import FEATURE_GROUPS

    groups = [
        [g for g, prefixes in FEATURE_GROUPS.items() if name.startswith(prefixes)]
        for name in SCHEMA.names
    ]
    assert all(len(g) == 1 for g in groups), [
        (n, g) for n, g in zip(SCHEMA.names, groups, strict=True) if len(g) != 1
    ]


def _train_on_saved(folder: Path, out_dir: Path, *options: str, run=run_in_process):
    """train.py for 20 epochs on ``folder``'s train.npz and val.npz (in this process
    unless ``run`` is :func:`conftest.run_cli`)."""
    data = ("--train", str(folder / "train.npz"), "--val", str(folder / "val.npz"))
    options = ("--calibrated-cars", "0", *options)  # the calibrated model: test_calibration
    return run("train.py", *data, "--out-dir", str(out_dir), "--epochs", "20", *options)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, easy_split):
    """train.py end to end on tiny saved datasets."""
    folder = tmp_path_factory.mktemp("run")
    train, test = easy_split
    save(train, folder / "train.npz")
    save(test, folder / "val.npz")
    result = _train_on_saved(folder, folder / "runs", "--name", "tiny", run=run_cli)
    assert result.returncode == 0, result.stderr
    return folder, result


def test_train_writes_model_and_baseline_and_prints_a_table(tiny_run):
    folder, result = tiny_run
    assert (folder / "runs/tiny/model.pt").is_file()
    assert (folder / "runs/tiny/baseline.json").is_file()
    assert "macro-F1" in result.stdout and "baseline" in result.stdout
    model = load_checkpoint(folder / "runs/tiny/model.pt")
    assert model.metrics_["model"]["n"] == 60
    # the windows of the training data (40 s), not the --duration-s default (60 s)
    assert (model.config_["duration_s"], model.config_["fs"]) == (40.0, 200.0)


def test_train_sets_the_alarm_threshold_on_validation_and_calibration_drives(
    tiny_run, easy_split, tmp_path
):
    folder, _ = tiny_run
    healthy = dataclasses.replace(easy_ranges(), healthy_share=1.0)
    calibration = generate(
        DatasetConfig(episodes=40, seed=13, duration_s=40.0, ranges=healthy), workers=2
    )
    save(calibration, tmp_path / "cal.npz")
    result = _train_on_saved(folder, tmp_path / "runs", "--calibration", str(tmp_path / "cal.npz"))
    assert result.returncode == 0, result.stderr
    model = load_checkpoint(tmp_path / "runs/default/model.pt")
    assert model.config_["calibration"] == str(tmp_path / "cal.npz")
    val = easy_split[1]
    pooled = np.concatenate(
        [val["features"][val["label"] == 0], calibration["features"][calibration["label"] == 0]]
    )
    assert pooled.shape == (int(np.sum(val["label"] == 0)) + 40, len(SCHEMA.names))
    expected = alarm_threshold(model.fault_score(pooled), 0.01)
    assert model.alarm_threshold_ == pytest.approx(expected)


def test_train_without_healthy_validation_drives_warns_in_one_line(tiny_run, tmp_path):
    folder, _ = tiny_run
    faulty = generate(
        DatasetConfig(
            episodes=12, seed=5, duration_s=40.0, ranges=ScenarioRanges(healthy_share=0.0)
        ),
        workers=1,
    )
    save(faulty, tmp_path / "faulty.npz")
    val = ("--val", str(tmp_path / "faulty.npz"))
    result = _train_on_saved(folder, tmp_path / "runs", *val, run=run_cli)  # the later --val wins
    assert result.returncode == 0, result.stderr
    assert "UserWarning" not in result.stderr  # Python's own warnings show in a real process
    warned = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert warned == [
        f"warning: {tmp_path / 'faulty.npz'}: no healthy drive, and no --calibration: no alarm "
        "threshold can be set, so the network declares its most probable class"
    ]
    assert load_checkpoint(tmp_path / "runs/default/model.pt").alarm_threshold_ is None


def test_default_validation_drives_come_from_the_training_files_fleet(tiny_run, tmp_path, cli):
    folder, _ = tiny_run
    result = cli(
        "train.py", "--train", str(folder / "train.npz"), "--val-episodes", "20",
        "--calibration-episodes", "10", "--cache-dir", str(tmp_path / "cache"),
        "--out-dir", str(tmp_path / "runs"), "--epochs", "3", "--calibrated-cars", "0",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    config = load_checkpoint(tmp_path / "runs/default/model.pt").config_
    trained = config["train_meta"]["ranges"]
    assert trained["noise"] == [0.0, 0.0]  # easy_ranges(), not the default fleet
    assert config["val_meta"]["ranges"] == trained
    assert config["calibration_meta"]["ranges"] == {**trained, "healthy_share": 1.0}


def test_train_on_healthy_drives_only_warns_that_faults_cannot_be_learnt(tiny_run, tmp_path):
    folder, _ = tiny_run
    ranges = dataclasses.replace(easy_ranges(), healthy_share=1.0)
    healthy = generate(DatasetConfig(episodes=8, seed=21, duration_s=40.0, ranges=ranges))
    save(healthy, tmp_path / "healthy.npz")
    result = _train_on_saved(folder, tmp_path / "runs", "--train", str(tmp_path / "healthy.npz"))
    assert result.returncode == 0, result.stderr
    warned = [line for line in result.stderr.splitlines() if line.startswith("warning:")]
    assert warned == [
        f"warning: {tmp_path / 'healthy.npz'}: no drive with a faulty fl, fr, rl, rr tyre: "
        "the network cannot learn to name them"
    ]


def test_evaluate_writes_metrics_and_plots(tiny_run, cli):
    folder, _ = tiny_run
    report = folder / "report"
    result = cli(
        "evaluate.py",
        "--model",
        str(folder / "runs/tiny/model.pt"),
        "--data",
        str(folder / "val.npz"),
        "--report",
        str(report),
        "--json",
    )
    assert result.returncode == 0, result.stderr
    assert "val.npz: 60 of its 60 episodes are the model's validation drives" in result.stderr
    assert "other generator/features code" not in result.stderr
    metrics = json.loads((report / "metrics.json").read_text())
    split = metrics["splits"]["test"]
    for key in (
        "accuracy",
        "macro_f1",
        "confusion_matrix",
        "false_alarm_rate",
        "bins",
        "deflation_mae_pct",
        "inference_ms_per_drive",
    ):
        assert key in split["model"] and key in split["baseline"]
    for png in (
        "confusion_matrices.png",
        "detection_vs_deflation.png",
        "deflation_pred_vs_true.png",
    ):
        assert (report / png).stat().st_size > 10_000
    assert json.loads(result.stdout)["splits"]["test"]["model"]["n"] == 60


def test_evaluate_warns_when_the_data_has_other_windows(tiny_run, cli, tmp_path):
    folder, _ = tiny_run
    short = generate(DatasetConfig(episodes=10, seed=77, duration_s=30.0), workers=1)
    save(short, tmp_path / "short.npz")
    model = str(folder / "runs/tiny/model.pt")
    result = cli("evaluate.py", "--model", model, "--data", str(tmp_path / "short.npz"))
    assert result.returncode == 0, result.stderr
    assert "windows of 30 s at 200 Hz, the model was trained on 40 s" in result.stderr


def test_evaluate_warns_when_data_or_model_come_from_other_code(tiny_run, cli, tmp_path):
    # A cached dataset or a checkpoint outlives the code that made its features:
    # scores and verdicts across code versions are not comparable, so say so.
    folder, _ = tiny_run
    model = folder / "runs/tiny/model.pt"
    data = generate(DatasetConfig(episodes=10, seed=78, duration_s=40.0), workers=1)
    meta = json.loads(str(data["meta"]))
    assert meta["code_fingerprint"] == load_checkpoint(model).config_["code_fingerprint"]
    data["meta"] = np.array(json.dumps({**meta, "code_fingerprint": "0" * 64}))
    save(data, tmp_path / "old.npz")
    result = cli("evaluate.py", "--model", str(model), "--data", str(tmp_path / "old.npz"))
    assert result.returncode == 0, result.stderr
    assert "old.npz: made by other generator/features code" in result.stderr

    payload = read_checkpoint(model)
    payload["config"]["code_fingerprint"] = "0" * 64
    torch.save(payload, tmp_path / "old.pt")
    shutil.copy(model.parent / "baseline.json", tmp_path / "baseline.json")
    drive = Path(__file__).parents[1] / "examples/drive_fl30.csv"
    result = cli("evaluate.py", "--model", str(tmp_path / "old.pt"), "--csv", str(drive))
    assert result.returncode == 0, result.stderr
    assert "old.pt: trained on features of other generator/features code" in result.stderr


def test_clis_refuse_bad_inputs_in_one_line(tiny_run, cli, tmp_path, monkeypatch):
    import evaluate
    import train

    folder, _ = tiny_run
    model = str(folder / "runs/tiny/model.pt")
    assert_one_line_error(cli("evaluate.py", "--model", str(tmp_path / "none.pt")), "no such file")
    (tmp_path / "junk.pt").write_bytes(b"junk")
    assert_one_line_error(cli("evaluate.py", "--model", str(tmp_path / "junk.pt")), "junk.pt")
    bad = generate(DatasetConfig(episodes=2, seed=1, duration_s=40.0), workers=1)
    bad["meta"] = np.array(
        json.dumps({"feature_schema": {"version": "x", "names": ["a"]}, "config": {}})
    )
    save(bad, tmp_path / "foreign.npz")
    assert_one_line_error(
        cli("evaluate.py", "--model", model, "--data", str(tmp_path / "foreign.npz")),
        "feature schema",
    )
    assert_one_line_error(cli("train.py", "--train", str(tmp_path / "missing.npz")), "no such file")
    same = str(folder / "train.npz")
    assert_one_line_error(cli("train.py", "--train", same, "--val", same), "also in the training")
    scored_on_train = cli("evaluate.py", "--model", model, "--data", same)
    assert_one_line_error(scored_on_train, "train.npz: 150 of its 150 episodes are in the model's")
    assert_one_line_error(cli("train.py", "--epochs", "0"), "--epochs")

    # Checked before any data are generated: with the default splits made unmakeable,
    # these must still fail on the argument.
    def no_data(*_args, **_kwargs):
        raise AssertionError("generated data before checking the arguments")

    with monkeypatch.context() as m:
        m.setattr(train, "default_split", no_data)
        m.setattr(evaluate, "default_splits", no_data)
        assert_one_line_error(cli("train.py", "--name", ""), "--name")
        (tmp_path / "afile").write_text("x")
        out_file = str(tmp_path / "afile")
        assert_one_line_error(cli("train.py", "--out-dir", out_file), "--out-dir")
        assert_one_line_error(cli("train.py", "--seed", "-1"), "--seed")
        # Output folders are checked before any work: the default report/ beside the
        # model, and the dataset cache.
        blocked = tmp_path / "blocked"
        blocked.mkdir()
        (blocked / "model.pt").write_bytes((folder / "runs/tiny/model.pt").read_bytes())
        (blocked / "report").write_text("a file")
        blocked_cli = cli("evaluate.py", "--model", str(blocked / "model.pt"))
        assert_one_line_error(blocked_cli, "report: exists and is not a folder")
        # ... and so are the files they will write: a folder in the way of one is refused now.
        (blocked / "report").unlink()
        (blocked / "report/metrics.json").mkdir(parents=True)
        blocked_cli = cli("evaluate.py", "--model", str(blocked / "model.pt"))
        assert_one_line_error(blocked_cli, "metrics.json is a folder, in the way of a file")
        (blocked / "runs/x/model.pt").mkdir(parents=True)
        in_the_way = cli("train.py", "--out-dir", str(blocked / "runs"), "--name", "x")
        assert_one_line_error(in_the_way, "model.pt is a folder, in the way of a file")
        assert_one_line_error(cli("train.py", "--cache-dir", out_file), "--cache-dir")
    few_healthy = generate(
        DatasetConfig(
            episodes=12, seed=5, duration_s=40.0, ranges=ScenarioRanges(healthy_share=0.0)
        ),
        workers=1,
    )
    save(few_healthy, tmp_path / "faulty.npz")
    only_faults = cli(
        "train.py", "--train", str(tmp_path / "faulty.npz"), "--val", str(folder / "val.npz")
    )
    assert_one_line_error(only_faults, "faulty.npz: 0 healthy drives")
    val = str(folder / "val.npz")
    no_healthy = cli(
        "train.py", "--train", same, "--val", val, "--calibration", str(tmp_path / "faulty.npz")
    )
    assert_one_line_error(no_healthy, "faulty.npz: no healthy drive to set the alarm threshold")
    reused = cli("train.py", "--train", same, "--val", val, "--calibration", same)
    assert_one_line_error(reused, "also in the training data")
    longer = generate(DatasetConfig(episodes=2, seed=77, duration_s=60.0), workers=1)
    save(longer, tmp_path / "longer.npz")
    other_windows = cli("train.py", "--train", same, "--val", str(tmp_path / "longer.npz"))
    assert_one_line_error(other_windows, "longer.npz: its windows (60 s at 200 Hz) differ")


WHEEL_F = [SCHEMA.index(f"wheel_{c}.f_hz") for c in ("fl", "fr", "rl", "rr")]


def _law(n=600, seed=0, nan_share=0.0, outliers=0):
    """Features where a faulty wheel's hop frequency follows f0 (1 - 0.004 deflation)
    exactly (plus 0.2 % scatter): the baseline's calibration slope is 1 / 0.004 = 250."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, len(SCHEMA.names)))
    label = rng.integers(0, 5, n)
    label[:60] = 0
    deflation = np.where(label > 0, rng.uniform(10, 50, n), 0.0)
    for k, col in enumerate(WHEEL_F):
        drop = np.where(label == k + 1, 0.004 * deflation, 0.0)
        x[:, col] = (10.0 + 0.5 * k) * (1 + rng.normal(0, 0.002, n)) * (1 - drop)
    x[rng.random(n) < nan_share, WHEEL_F[0]] = np.nan  # modes not found
    x[:outliers, WHEEL_F[1]] = 30.0  # mis-identified healthy modes
    return x, np.column_stack([label, deflation])


def test_deflations_on_the_bin_edges_fall_in_one_bin_each():
    # 10, 20, 30, 40 and 50 % are values the project pins: each belongs to the bin it
    # starts, and 50 % to the last, by hand.
    label = np.array([1, 2, 3, 4, 1])
    deflation = [10.0, 20.0, 30.0, 40.0, 50.0]  # a plain list is accepted too
    result = scores(label, deflation, label, deflation)
    assert [b["n"] for b in result["bins"]] == [1, 1, 1, 2]
    lab = np.r_[np.zeros(50, int), label]
    score = np.r_[np.arange(50) / 100, [0.0, 1.0, 1.0, 1.0, 1.0]]  # the 10 % drive lowest
    points = operating_points(lab, np.r_[np.zeros(50), deflation], score)
    assert points[0]["bins_detection_rate"] == [0.0, 1.0, 1.0, 1.0]


def test_baseline_reference_is_the_median_and_scaled_mad_of_the_modes_found():
    # Against numpy and scipy on healthy rows with 20 % of one mode missing (NaN) and
    # five outliers in another: NaN must not enter (it would make every reference NaN
    # and silence the baseline), and the scatter is the MAD scaled to a normal sigma.
    from scipy.stats import median_abs_deviation

    x, y = _law(nan_share=0.2, outliers=5)
    baseline = ThresholdBaseline().fit(x, y)
    healthy = x[y[:, 0] == 0]
    for col, corner in zip(WHEEL_F, ("fl", "fr", "rl", "rr"), strict=True):
        values = healthy[:, col][np.isfinite(healthy[:, col])]
        name = f"wheel_{corner}.f_hz"
        assert baseline.reference_[name] == pytest.approx(np.median(values), rel=1e-12)
        scatter = median_abs_deviation(values, scale="normal")
        assert baseline.scatter_[name] == pytest.approx(scatter, rel=1e-4)


def test_baseline_calibration_recovers_a_planted_linear_law():
    x, y = _law()
    baseline = ThresholdBaseline().fit(x, y)
    slope, intercept = baseline.calibration_
    assert slope == pytest.approx(250.0, rel=0.05) and abs(intercept) < 2.0
    located = (y[:, 0] > 0) & (baseline.predict(x) == y[:, 0])
    assert located.sum() > 300
    assert np.mean(np.abs(baseline.predict_deflation(x)[located] - y[located, 1])) < 2.0


def test_deflation_estimates_stay_within_0_and_100_percent():
    x, y = _law()
    raised = x.copy()
    raised[:, WHEEL_F] *= 1.5  # frequencies above the reference: a negative drop
    estimates = ThresholdBaseline().fit(x, y).predict_wheel_deflations(raised)
    assert estimates.min() >= 0.0 and estimates.max() <= 100.0
    model = TyreFaultClassifier(max_epochs=2).fit(*_law(n=300))
    for bias, bound in ((-500.0, 0.0), (500.0, 100.0)):
        with torch.no_grad():
            model.net_.deflation.bias.fill_(bias)
        np.testing.assert_array_equal(model.predict_wheel_deflations(x), bound)
        model.alarm_threshold_ = -np.inf  # every row declared: the declared wheel's value
        np.testing.assert_array_equal(model.predict_deflation(x), bound)


def test_the_standardiser_is_scikit_learns_with_missing_modes_at_the_mean():
    from sklearn.preprocessing import StandardScaler

    rng = np.random.default_rng(1)
    x = rng.normal(5.0, [1.0, 10.0, 100.0], (200, 3))
    x[rng.random((200, 3)) < 0.2] = np.nan
    expected = np.nan_to_num(StandardScaler().fit(x).transform(x), nan=0.0)
    np.testing.assert_allclose(Standardiser().fit(x).transform(x), expected, rtol=1e-5, atol=1e-6)


def test_fault_log_odds_and_declared_deflation_by_hand():
    from scipy.special import softmax

    logits = torch.tensor([[0.3, -1.0, 2.0, 0.5, -0.2], [4.0, 0.0, 0.1, -3.0, 1.0]])
    p_none = softmax(logits.double().numpy(), axis=1)[:, 0]
    np.testing.assert_allclose(_fault_log_odds(logits), np.log((1 - p_none) / p_none), rtol=1e-12)
    wheels = np.arange(20.0).reshape(5, 4)
    np.testing.assert_array_equal(
        declared_deflation(np.arange(5), wheels), [0.0, 4.0, 9.0, 14.0, 19.0]
    )


def test_an_alarm_always_names_a_wheel():
    x, y = _law(n=300)
    model = TyreFaultClassifier(max_epochs=2).fit(x, y)
    model.alarm_threshold_ = -np.inf
    expected = 1 + np.argmax(model.predict_proba(x)[:, 1:], axis=1)
    np.testing.assert_array_equal(model.predict(x), expected)


class _Captured(Exception):
    pass


def test_class_weights_are_balanced_and_held_out_rows_leave_the_training(monkeypatch):
    # Against scikit-learn's "balanced" weights; without X_val, val_fraction (0.15) of
    # the 400 rows, 60, are held out of the training rows.
    from sklearn.utils.class_weight import compute_class_weight

    seen = {}

    def capture(self, train, val, weight, progress):
        seen.update(weight=weight.numpy(), train=len(train[0]), val=len(val[0]))
        raise _Captured

    monkeypatch.setattr(TyreFaultClassifier, "_train", capture)
    x, y = _law(n=400)
    with pytest.raises(_Captured):
        TyreFaultClassifier(false_alarm_budget=None).fit(x, y, x[:50], y[:50])
    balanced = compute_class_weight("balanced", classes=np.arange(5), y=y[:, 0].astype(int))
    np.testing.assert_allclose(seen["weight"], balanced, rtol=1e-6)
    with pytest.raises(_Captured):
        TyreFaultClassifier(false_alarm_budget=None).fit(x, y)
    assert (seen["train"], seen["val"]) == (340, 60)


@pytest.mark.parametrize("budget", [-0.1, 1.0, 1.5, np.nan])
def test_a_false_alarm_budget_outside_0_1_is_refused_before_training(budget):
    x, y = _law(n=100)
    with pytest.raises(ValueError, match="false_alarm_budget must lie in"):
        TyreFaultClassifier(max_epochs=1, false_alarm_budget=budget).fit(x, y)


def test_training_setup_reads_a_checkpoints_training_data_and_its_gaps():
    ranges = json.loads(json.dumps(dataclasses.asdict(easy_ranges())))  # as a checkpoint holds it
    config = {"duration_s": 40.0, "fs": 100.0, "train_meta": {"preset": "paper", "ranges": ranges}}

    def setup(config):
        s = TrainedSetup.from_config(config)
        return s.preset, s.ranges, s.duration_s, s.fs_hz

    assert setup(config) == ("paper", easy_ranges(), 40.0, 100.0)
    assert setup({}) == ("paper", None, 60.0, 200.0)  # an old checkpoint
