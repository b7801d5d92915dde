"""Training a tiny network on tiny data: the loss decreases, early stopping restores the
best weights, runs are deterministic, the checkpoint round-trips, the commands work."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_networks import NetworkSettings, TrainSettings
from tremor_networks.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from tremor_networks.training import predict, train_network

TINY = TrainSettings(max_epochs=4, batch_size=16, seed=0, device="cpu")


@pytest.fixture(scope="module")
def record_path(tmp_path_factory):
    """A 12 s synthetic subject (S1) in the dataset layout."""
    from tremor_data.synthetic import default_subject, write_subject

    path, _ = write_subject(replace(default_subject("S1"), duration_s=12.0), tmp_path_factory.mktemp("nn_data"))
    return path


@pytest.fixture(scope="module")
def dataset(record_path):
    """200 Hz, 1 s of FE angle in, 0.1 s (20 samples) out, every second window."""
    from tremor_data import PreprocessSettings, load_record, preprocess
    from tremor_data.dataset import TremorDataset, WindowSettings

    processed = preprocess(load_record(record_path), PreprocessSettings(rate_hz=200.0))
    return TremorDataset(processed, WindowSettings(stride=2, inputs=("angle_fe",), targets=("angle_fe",)))


@pytest.fixture(scope="module")
def trained(dataset):
    return train_network(dataset, NetworkSettings("seq_cnn_lstm1"), TINY, progress=False)


def test_training_loss_decreases(trained):
    losses = [h["train_loss"] for h in trained.history]
    assert len(losses) == TINY.max_epochs
    assert losses[-1] < 0.5 * losses[0]
    assert all(np.isfinite(h["validation_loss"]) for h in trained.history)


def test_best_weights_are_restored(trained, dataset):
    validation = [h["validation_loss"] for h in trained.history]
    assert trained.best_epoch == int(np.argmin(validation)) + 1
    split = dataset.split("validation")
    guess = predict(trained.model, split.inputs)
    assert_allclose(np.mean((guess - split.targets[..., 0]) ** 2), min(validation), rtol=1e-5)


def test_early_stopping_after_patience(dataset):
    # a learning rate this high makes the validation loss jump about: training stops
    # `patience` epochs after the best one, long before max_epochs
    result = train_network(dataset, NetworkSettings("cnn1"),
                           replace(TINY, learning_rate=1.0, patience=2, max_epochs=30), progress=False)
    assert result.stopped_early
    assert len(result.history) == result.best_epoch + 2
    # the weights are the best epoch's, not the last one's
    split = dataset.split("validation")
    mse = np.mean((predict(result.model, split.inputs) - split.targets[..., 0]) ** 2)
    assert_allclose(mse, result.history[result.best_epoch - 1]["validation_mse"], rtol=1e-5)
    assert not np.isclose(mse, result.history[-1]["validation_mse"], rtol=1e-3)


def test_seeded_training_is_deterministic(dataset, trained):
    again = train_network(dataset, NetworkSettings("seq_cnn_lstm1"), TINY, progress=False)
    for name, tensor in trained.model.state_dict().items():
        assert torch.equal(tensor, again.model.state_dict()[name]), name
    other = train_network(dataset, NetworkSettings("seq_cnn_lstm1"), replace(TINY, seed=1, max_epochs=1),
                          progress=False)
    assert not torch.equal(other.model.out.weight, trained.model.out.weight)


def test_the_validation_loss_with_constraint_terms_is_eq_2_11_recomputed_in_numpy(dataset):
    """The best epoch's recorded validation loss and MSE equal eq. 2.8-2.11 evaluated in
    float64 numpy on the returned (best) model's validation forecasts."""
    gamma1, gamma2 = 0.1, 0.05
    result = train_network(dataset, NetworkSettings("cnn1"), replace(TINY, max_epochs=2, gamma1=gamma1, gamma2=gamma2),
                           progress=False)
    split = dataset.split("validation")
    error = predict(result.model, split.inputs).astype(float) - split.targets[..., 0]
    mse = np.mean(error ** 2)
    expected = mse + gamma1 * np.mean(np.diff(error, 1, axis=1) ** 2) + gamma2 * np.mean(np.diff(error, 2, axis=1) ** 2)
    best = result.history[result.best_epoch - 1]
    assert_allclose(best["validation_mse"], mse, rtol=1e-5)
    assert_allclose(best["validation_loss"], expected, rtol=1e-5)
    assert expected > mse * (1 + 1e-6)   # the difference terms are not vanishing here


def test_test_metrics_are_in_the_checkpoint(trained, dataset):
    test = trained.checkpoint.metrics["test"]
    split = dataset.split("test")
    assert test["windows"] == len(split)
    guess = predict(trained.model, split.inputs)
    assert_allclose(test["rmse"], np.sqrt(np.mean((guess - split.targets[..., 0]) ** 2)), rtol=1e-6)
    assert set(test) >= {"rmse", "r2", "pearson", "rmse_per_step"}


def test_checkpoint_round_trips(trained, dataset, tmp_path):
    path = save_checkpoint(tmp_path / "m.pt", trained.checkpoint)
    loaded = load_checkpoint(path)
    assert (loaded.rate_hz, loaded.horizon, loaded.input_samples) == (200.0, 20, 200)
    assert loaded.network == NetworkSettings("seq_cnn_lstm1")
    assert loaded.scaler == dataset.scaler.to_dict()
    assert loaded.inputs == ("angle_fe",) and loaded.targets == ("angle_fe",)
    assert loaded.training["seed"] == 0 and loaded.training["best_epoch"] == trained.best_epoch
    x = np.ascontiguousarray(dataset.split("test").inputs[:8])
    assert_allclose(predict(loaded.build_model(), x), predict(trained.model, x), rtol=0, atol=0)


class Payload:
    """Stands for any object a pickle could smuggle in."""


def test_checkpoint_refuses_pickled_objects(tmp_path):
    torch.save({"format": "tremor-networks-checkpoint", "version": 1, "object": Payload()}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match="objects other than tensors"):
        load_checkpoint(tmp_path / "evil.pt")
    torch.save({"state_dict": {}}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a tremor-networks checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_untrainable_dataset_is_refused_with_every_reason(dataset):
    with pytest.raises(SettingsError) as error:
        train_network(dataset, NetworkSettings("cnn1"), replace(TINY, batch_size=0, device="tpu"), progress=False)
    assert len(error.value.problems) == 2


def test_commands_train_and_evaluate(record_path, tmp_path, capsys):
    from tremorsim.cli import main

    out = tmp_path / "inloop.pt"
    assert main(["nn", "train", str(record_path), "--rate", "200", "--inputs", "angle_fe", "--stride", "4",
                 "--epochs", "2", "--batch-size", "16", "--architecture", "cnn1", "--out", str(out),
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "CNN 1" in printed and "R2" in printed
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["seed"] == 0 and "--architecture cnn1" in summary["command"]
    assert "--bn-momentum 0.9" in summary["command"] and "--rate-fan-in 1000" in summary["command"]
    assert load_checkpoint(out).network.batchnorm_momentum == 0.9
    assert main(["nn", "evaluate", str(out), str(record_path), "--json"]) == 0
    scores = json.loads(capsys.readouterr().out)
    # the same record and scaling as at training: the same test scores
    assert_allclose(scores["rmse"], summary["test"]["rmse"], rtol=1e-5)
    assert main(["nn", "train", str(record_path), "--inputs", "angle_fe,bogus", "--gamma1", "-1",
                 "--bn-momentum", "1"]) == 2
    error = capsys.readouterr().err
    assert "unknown channel 'bogus'" in error and "gamma1 must be in [0, 1000]" in error
    assert "batchnorm_momentum must be in [0, 1) (-), got 1.0" in error


@pytest.mark.slow
def test_seq_cnn_lstm1_learns_a_60_s_subject_at_1_khz(tmp_path):
    """The thesis's setting (EMG envelopes + FE angle, 1 s -> 100 ms at 1 kHz) on a 60 s
    synthetic subject, every 10th window, 6 epochs: the forecast follows the tremor."""
    from tremor_data import PreprocessSettings, load_record, preprocess
    from tremor_data.dataset import TremorDataset, WindowSettings
    from tremor_data.synthetic import default_subject, write_subject

    path, _ = write_subject(default_subject("S1"), tmp_path)
    dataset = TremorDataset(preprocess(load_record(path), PreprocessSettings(rate_hz=1000.0)),
                            WindowSettings(stride=10))
    result = train_network(dataset, NetworkSettings("seq_cnn_lstm1"),
                           TrainSettings(max_epochs=6, seed=0, device="cpu"), progress=False)
    test = result.checkpoint.metrics["test"]
    assert test["pearson"] > 0.8 and test["r2"] > 0.4


def test_device_choice():
    from tremor_networks.training import resolve_device

    assert resolve_device("cpu").type == "cpu"
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(SettingsError, match="torch sees no GPU"):
            resolve_device("cuda")


def test_trained_checkpoint_serves_in_the_loop(trained, dataset, tmp_path):
    # the tiny model is a one-channel 200 Hz, 200 -> 20 network: what the loop needs
    from predictor_fmu.predictor import TremorHistory
    from tremor_networks.forecaster import NetworkForecast

    backend = NetworkForecast(save_checkpoint(tmp_path / "m.pt", trained.checkpoint), sample_time=0.005, horizon=20)
    split = dataset.split("test")
    window = dataset.scaler.inverse("angle_fe", split.inputs[5, :, 0])   # rad, as observed
    history = TremorHistory(400, 2)
    for value in window:
        history.push([0.0, value])
    want = dataset.scaler.inverse("angle_fe", predict(trained.model, split.inputs[5:6])[0])
    assert_allclose(backend.forecast(history)[:, 1], want, rtol=0, atol=1e-5)


# The convolutional networks at the thesis's 1 kHz: their final Dense layer reads 15936
# features (CNN 1: 498 x 32). A 12 s subject of FE angle alone, every 20th window (329 for
# training). Measured: test MSE over the constant forecast's 0.33 (CNN 1, 3 epochs), 0.83
# (CNN 2), 0.32 (Y CNN-LSTM 1), 0.50 (Y CNN-LSTM 2, 4 epochs); at one rate 7.2, 7.9, 3.3, 4.3.
@pytest.fixture(scope="module")
def dataset_1khz(tmp_path_factory):
    from tremor_data import PreprocessSettings, load_record, preprocess
    from tremor_data.dataset import TremorDataset, WindowSettings
    from tremor_data.synthetic import default_subject, write_subject

    path, _ = write_subject(replace(default_subject("S1"), duration_s=12.0), tmp_path_factory.mktemp("nn_1khz"))
    return TremorDataset(preprocess(load_record(path), PreprocessSettings(rate_hz=1000.0)),
                         WindowSettings(stride=20, inputs=("angle_fe",), targets=("angle_fe",)))


def _test_mse_over_constant(result, dataset) -> float:
    """Test MSE of ``result``'s model over that of the constant forecast (the training mean)."""
    test, train = dataset.split("test"), dataset.split("train")
    mse = np.mean((predict(result.model, test.inputs) - test.targets[..., 0]) ** 2)
    return float(mse / np.mean((test.targets[..., 0] - train.targets[..., 0].mean()) ** 2))


def test_wide_dense_layers_learn_at_a_rate_scaled_by_their_fan_in():
    from tremor_networks.architectures import build_network
    from tremor_networks.training import adam_groups

    model = build_network(NetworkSettings("cnn1"), 1000, 3, 100)
    assert model.out.in_features == 15936
    groups = adam_groups(model, 1e-3, 1000)
    assert [g["lr"] for g in groups] == [1e-3, pytest.approx(1e-3 * 1000 / 15936)]
    assert {id(p) for p in groups[1]["params"]} == {id(model.out.weight), id(model.out.bias)}
    every = [p for p in model.parameters() if p.requires_grad]
    assert sorted(id(p) for g in groups for p in g["params"]) == sorted(id(p) for p in every)
    one = adam_groups(model, 1e-3, 0)
    assert len(one) == 1 and len(one[0]["params"]) == len(every)


def test_cnn1_at_1_khz_with_the_listings_tanh_output_trains_and_collapses_at_one_rate(dataset_1khz):
    """A collapsed network ends worse than a constant forecast: so does CNN 1 when every
    layer learns at one rate (the thesis's training), not when the wide Dense layer's rate
    is scaled by its fan-in (the default)."""
    settings = NetworkSettings("cnn1", batchnorm_momentum=0.9)
    trained = train_network(dataset_1khz, settings, replace(TINY, max_epochs=3), progress=False)
    assert trained.model.out.in_features == 498 * 32   # (1000 - 4) // 2 steps x 32 filters
    assert _test_mse_over_constant(trained, dataset_1khz) < 0.5
    collapsed = train_network(dataset_1khz, settings, replace(TINY, max_epochs=3, rate_fan_in=0), progress=False)
    assert _test_mse_over_constant(collapsed, dataset_1khz) > 1.0


@pytest.mark.slow
@pytest.mark.parametrize("architecture", ["cnn2", "y_cnn_lstm1", "y_cnn_lstm2"])
def test_the_other_convolutional_networks_beat_a_constant_forecast_at_1_khz(dataset_1khz, architecture):
    result = train_network(dataset_1khz, NetworkSettings(architecture, batchnorm_momentum=0.9), TINY, progress=False)
    assert _test_mse_over_constant(result, dataset_1khz) < 1.0
