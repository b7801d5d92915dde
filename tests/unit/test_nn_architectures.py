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
# EMG envelopes + FE angle) in, 100 samples out. Computed by hand from Keras's formulas:
#   Dense(n) on m inputs:        m*n + n
#   Conv1D(f, k) on c channels:  k*c*f + f         (valid: length L -> L - k + 1)
#   BatchNormalization on c:     4c (2c trainable gamma/beta, 2c moving mean/variance)
#   MaxPooling1D(2):             0                 (length L -> floor(L / 2))
#   LSTM(u) on c features:       4*u*(c + u + 1)   (one bias per gate)
# conv1 3->32: 5*3*32+32 = 512; BN32: 128; length 1000 -> 996 -> 498
# conv2 32->64: 5*32*64+64 = 10304; BN64: 256; length 498 -> 494 -> 247
# LSTM 3->32: 4*32*36 = 4608; LSTM 32->32: 4*32*65 = 8320; LSTM 64->32: 4*32*97 = 12416
KERAS_TOTAL = {
    # 3000*1000+1000 = 3001000; 1000*500+500 = 500500; 500*100+100 = 50100
    "mlp": 3_001_000 + 500_500 + 50_100,                               # 3 551 600
    # 512 + 128 + Dense(498*32 = 15936 -> 100) 1593700
    "cnn1": 512 + 128 + 1_593_700,                                     # 1 594 340
    # 512 + 128 + 10304 + 256 + Dense(247*64 = 15808 -> 100) 1580900
    "cnn2": 512 + 128 + 10_304 + 256 + 1_580_900,                      # 1 592 100
    # 4608 + Dense(1000*32 = 32000 -> 100) 3200100
    "lstm1": 4_608 + 3_200_100,                                        # 3 204 708
    # 512 + 128 + LSTM(32) 8320 + Dense(498*32 -> 100) 1593700
    "seq_cnn_lstm1": 512 + 128 + 8_320 + 1_593_700,                    # 1 602 660
    # 512 + 128 + 10304 + 256 + LSTM(64) 12416 + LSTM(32) 8320 + Dense(247*32 = 7904 -> 100) 790500
    "seq_cnn_lstm2": 512 + 128 + 10_304 + 256 + 12_416 + 8_320 + 790_500,   # 822 436
    # CNN branch 512 + 128 + 1593700; LSTM branch 4608 + 3200100; Dense(200 -> 100) 20100
    "y_cnn_lstm1": 512 + 128 + 1_593_700 + 4_608 + 3_200_100 + 20_100,      # 4 819 148
    # CNN branch 512 + 128 + 10304 + 256 + 1580900; LSTM branch 4608 + 8320 + 3200100; top 20100
    "y_cnn_lstm2": 512 + 128 + 10_304 + 256 + 1_580_900 + 4_608 + 8_320 + 3_200_100 + 20_100,  # 4 825 228
}
KERAS_NON_TRAINABLE = {"mlp": 0, "lstm1": 0, "cnn1": 64, "seq_cnn_lstm1": 64, "y_cnn_lstm1": 64,
                       "cnn2": 192, "seq_cnn_lstm2": 192, "y_cnn_lstm2": 192}   # BN moving mean + variance


def test_expected_counts_are_the_hand_computed_totals():
    # the literal totals, so a slip in the sums above cannot hide
    assert KERAS_TOTAL == {"mlp": 3551600, "cnn1": 1594340, "cnn2": 1592100, "lstm1": 3204708,
                           "seq_cnn_lstm1": 1602660, "seq_cnn_lstm2": 822436, "y_cnn_lstm1": 4819148,
                           "y_cnn_lstm2": 4825228}
    assert set(KERAS_TOTAL) == set(ARCHITECTURES)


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
