"""The eight appendix-A networks: output shapes, Keras parameter counts, Keras semantics."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_networks import ARCHITECTURES, NetworkSettings, TrainSettings
from tremor_networks.architectures import build_network, parameter_counts

# Keras model.summary() counts for the thesis's windows: 1000 samples x 3 channels (two
# EMG envelopes + FE angle) in, 100 samples out, from Keras's parameter formulas per layer
# (valid Conv1D: length L -> L - k + 1; MaxPooling1D(2): L -> floor(L / 2), no parameters).


def dense(inputs, units):
    return inputs * units + units


def conv1d(channels, filters, kernel=5):
    return kernel * channels * filters + filters


def batchnorm(channels):
    return 4 * channels   # gamma, beta (trainable), moving mean and variance


def lstm(features, units=32):
    return 4 * units * (features + units + 1)   # one bias per gate


CNN1 = conv1d(3, 32) + batchnorm(32)                          # 1000 -> 996 -> 498 samples, 32 channels
CNN2 = CNN1 + conv1d(32, 64) + batchnorm(64)                  # 498 -> 494 -> 247 samples, 64 channels
KERAS_TOTAL = {                                                # the totals as model.summary() prints them
    "mlp": dense(3000, 1000) + dense(1000, 500) + dense(500, 100),             # 3 551 600
    "cnn1": CNN1 + dense(498 * 32, 100),                                        # 1 594 340
    "cnn2": CNN2 + dense(247 * 64, 100),                                        # 1 592 100
    "lstm1": lstm(3) + dense(1000 * 32, 100),                                   # 3 204 708
    "seq_cnn_lstm1": CNN1 + lstm(32) + dense(498 * 32, 100),                    # 1 602 660
    "seq_cnn_lstm2": CNN2 + lstm(64) + lstm(32) + dense(247 * 32, 100),          # 822 436
    # two branches (CNN, LSTM), each with its Dense to 100, joined by a Dense(200 -> 100)
    "y_cnn_lstm1": CNN1 + dense(498 * 32, 100) + lstm(3) + dense(1000 * 32, 100) + dense(200, 100),  # 4 819 148
    "y_cnn_lstm2": (CNN2 + dense(247 * 64, 100) + lstm(3) + lstm(32) + dense(1000 * 32, 100)
                    + dense(200, 100)),                                         # 4 825 228
}
KERAS_NON_TRAINABLE = {"mlp": 0, "lstm1": 0, "cnn1": 64, "seq_cnn_lstm1": 64, "y_cnn_lstm1": 64,
                       "cnn2": 192, "seq_cnn_lstm2": 192, "y_cnn_lstm2": 192}   # BN moving mean + variance


@pytest.mark.parametrize("architecture", ARCHITECTURES)
def test_shape_and_parameter_count_match_keras(architecture):
    torch.manual_seed(0)
    model = build_network(NetworkSettings(architecture), input_samples=1000, n_inputs=3, horizon=100)
    counts = parameter_counts(model)
    assert counts["total"] == KERAS_TOTAL[architecture]
    assert counts["non_trainable"] == KERAS_NON_TRAINABLE[architecture]
    with torch.inference_mode():
        out = model.eval()(torch.rand(2, 1000, 3))
    assert out.shape == (2, 100)
    assert torch.all(out.abs() <= 1.0)   # Dense(..., tanh) at the output


def test_in_loop_shape_200_hz():
    model = build_network(NetworkSettings("seq_cnn_lstm1"), input_samples=200, n_inputs=1, horizon=20)
    # conv 5*1*32+32 = 192, BN 128, LSTM 8320, Dense(98*32 = 3136 -> 20) 62740
    assert parameter_counts(model)["total"] == 192 + 128 + 8_320 + 62_740
    assert model.eval()(torch.zeros(1, 200, 1)).shape == (1, 20)


def test_keras_semantics_of_the_layers():
    torch.manual_seed(0)
    model = build_network(NetworkSettings("seq_cnn_lstm2"), 200, 3, 20)
    bn = [m for m in model.modules() if isinstance(m, torch.nn.BatchNorm1d)]
    assert [m.eps for m in bn] == [1e-3, 1e-3] and [m.momentum for m in bn] == [0.01, 0.01]
    lstm = model.lstm.lstm
    assert lstm.num_layers == 2 and lstm.hidden_size == 32
    for layer in range(2):
        bias_hh = getattr(lstm, f"bias_hh_l{layer}")
        assert not bias_hh.requires_grad and torch.count_nonzero(bias_hh) == 0
        bias_ih = getattr(lstm, f"bias_ih_l{layer}").detach().numpy()
        assert_allclose(bias_ih[32:64], 1.0)            # unit_forget_bias
        assert_allclose(np.delete(bias_ih, np.s_[32:64]), 0.0)
    conv = model.conv.layers
    # tanh before BatchNorm, as Conv1D(activation='tanh') then BatchNormalization()
    assert [type(m).__name__ for m in conv[:4]] == ["Conv1d", "Tanh", "BatchNorm1d", "MaxPool1d"]


@pytest.mark.parametrize("architecture, last_rows", [("lstm1", 1), ("cnn1", 1)])
def test_flatten_is_time_major_as_keras(architecture, last_rows):
    # the last input sample reaches only the last (time) row of the flattened features in
    # Keras's (time, channels) order: with the Dense weights of that row zeroed, the
    # forecast cannot see it; with any other row zeroed instead, it does
    torch.manual_seed(0)
    model = build_network(NetworkSettings(architecture), 1000, 3, 100).eval()
    x = torch.rand(1, 1000, 3)
    moved = x.clone()
    moved[0, -1] += 1.0
    width = 32  # LSTM units / conv filters per time row
    with torch.no_grad():
        model.out.weight[:, -last_rows * width:] = 0.0
        assert torch.equal(model(x), model(moved))
        model.out.weight[:, -last_rows * width:] = 0.01
        model.out.weight[:, :width] = 0.0
        assert not torch.equal(model(x), model(moved))


def test_y_network_dropout_only_in_training():
    """In training mode dropout (p = 0.2) makes two passes differ; in evaluation mode the
    network equals a copy of itself with every dropout layer removed."""
    import copy

    torch.manual_seed(0)
    model = build_network(NetworkSettings("y_cnn_lstm1"), 100, 3, 10)
    assert any(isinstance(m, torch.nn.Dropout) and m.p == 0.2 for m in model.conv.modules())
    x = torch.rand(4, 100, 3)
    model.train()
    with torch.no_grad():
        assert not torch.equal(model(x), model(x))
    without = copy.deepcopy(model)
    for parent in without.modules():
        for name, child in parent.named_children():
            if isinstance(child, torch.nn.Dropout):
                setattr(parent, name, torch.nn.Identity())
    model.eval()
    without.eval()
    with torch.no_grad():
        assert torch.equal(model(x), without(x))


def test_too_short_window_is_refused_with_the_reason():
    with pytest.raises(SettingsError, match="cnn2 needs more than 12 input samples"):
        build_network(NetworkSettings("cnn2"), 12, 3, 5)


def test_settings_list_every_problem_and_reject_unknown_options():
    problems = NetworkSettings(architecture="transformer", kernel_size=0, lstm_units=2.5, dropout=1.0).validate()
    assert len(problems) == 4
    assert any("architecture" in p and "'transformer'" in p for p in problems)
    assert any("kernel_size must be an integer in [1, 64] samples, got 0" == p for p in problems)
    train = TrainSettings(learning_rate=0.0, batch_size=0, gamma1=-1.0, device="tpu").validate()
    assert len(train) == 4
    with pytest.raises(SettingsError, match="unknown option 'lr'"):
        TrainSettings.from_mapping({"lr": 0.1})
    assert NetworkSettings.from_mapping({"architecture": "cnn1", "conv_filters": [8, 16]}).conv_filters == (8, 16)


@pytest.mark.parametrize("architecture", ["cnn1", "mlp", "y_cnn_lstm1"])
def test_activation_replaces_tanh_in_conv_and_dense_layers(architecture):
    x = torch.rand(2, 40, 3)
    outputs, counts = {}, set()
    for activation in ("tanh", "relu", "leaky_relu", "sigmoid"):
        torch.manual_seed(0)
        model = build_network(NetworkSettings(architecture, mlp_units=(16, 8), activation=activation), 40, 3, 5)
        counts.add(parameter_counts(model)["total"])
        with torch.no_grad():
            outputs[activation] = model.eval()(x).numpy()
    assert len(counts) == 1                                 # activations add no parameters
    assert np.all((outputs["sigmoid"] > 0) & (outputs["sigmoid"] < 1))
    assert np.all(outputs["relu"] >= 0)
    assert not np.allclose(outputs["tanh"], outputs["leaky_relu"])
    assert NetworkSettings(activation="gelu").validate() == [
        "activation must be one of 'tanh', 'relu', 'leaky_relu', 'sigmoid', got 'gelu'"]
