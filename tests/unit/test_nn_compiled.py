"""The compiled engine (tremor_networks/network_kernel.c) against torch's own forward pass:
float32 equal to eager torch within ``FLOAT32_TOLERANCE`` for every network it runs, by the
vectorised build and by the portable one (plain C, the C library's tanh / exp); its float16
and int8 weights change a forecast by no more than the analytic bound of their rounding
(|dy| <= |dW| |h| through a 1-Lipschitz output); the parts the online fine-tuning reads;
refusal of the Y networks; without a compiler, ONNX Runtime with a warning."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from tremor_networks import NetworkSettings
from tremor_networks.architectures import ScaledParts, build_network
from tremor_networks.compiled import (FLOAT32_TOLERANCE, CompiledRunner, CompiledUnsupported, input_levels,
                                      load_library, quantised_weights)

WINDOW = {"scaling": "window", "residual": "linear", "output_activation": "linear"}


def _network(architecture, samples, channels, horizon, seed=0, **options):
    """A network with trained-looking state: BatchNorm statistics and affine away from (0, 1),
    and, window-scaled, a non-zero head and linear predictor."""
    torch.manual_seed(seed)
    model = build_network(NetworkSettings(architecture, **options), samples, channels, horizon).eval()
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(-2.0, 2.0)
                m.bias.uniform_(-1.0, 1.0)
        if options.get("scaling") == "window":
            model.body.out.weight.normal_(0.0, 0.05)
            model.body.out.bias.normal_(0.0, 0.1)
            model.linear.weight.normal_(0.0, 0.05)
    return model


def _inputs(batch, samples, channels, seed=1):
    t = np.arange(samples) * 0.005
    rng = np.random.default_rng(seed)
    x = 0.2 * np.sin(2 * np.pi * 5.0 * t)[None, :, None] + 0.05 * rng.standard_normal((batch, samples, channels))
    return (x + 0.3).astype(np.float32)


def _assert_close_to_torch(model, samples, channels, batch=2, portable=False):
    x = _inputs(batch, samples, channels)
    with torch.no_grad():
        expected = model(torch.from_numpy(x)).numpy()
    runner = CompiledRunner(model, samples, channels, batch, portable=portable)
    runner.input[:] = x
    got = runner.run()
    assert got.shape == expected.shape
    assert np.abs(got - expected).max() <= FLOAT32_TOLERANCE * (1.0 + np.abs(expected).max())
    return runner


CASES = [("seq_cnn_lstm1", 200, 1, 20, {}), ("seq_cnn_lstm1", 200, 1, 20, WINDOW), ("mlp", 200, 1, 20, WINDOW),
         ("cnn1", 120, 3, 10, {}), ("cnn2", 150, 2, 12, {"activation": "relu"}), ("lstm1", 60, 2, 5, {}),
         ("seq_cnn_lstm2", 150, 1, 20, {"activation": "leaky_relu"}), ("mlp", 50, 3, 7, {"activation": "sigmoid"}),
         ("lstm1", 40, 1, 3, {"lstm_units": 20})]   # units in a block of 16 and one of 8


@pytest.mark.parametrize("portable", [False, True], ids=["native", "portable"])
@pytest.mark.parametrize("architecture, samples, channels, horizon, options", CASES,
                         ids=[f"{c[0]}-{c[4].get('scaling', 'minmax')}-{c[4].get('activation', 'tanh')}-{c[4].get('lstm_units', 32)}"
                              for c in CASES])
def test_float32_equals_torch(architecture, samples, channels, horizon, options, portable):
    _assert_close_to_torch(_network(architecture, samples, channels, horizon, **options), samples, channels,
                           portable=portable)


def test_the_native_build_is_the_vectorised_one_where_the_processor_has_avx2_fma_f16c():
    flags = set()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pytest.skip("no /proc/cpuinfo")
    assert bool(load_library().network_kernel_simd()) == ({"avx2", "fma", "f16c"} <= flags)
    assert not load_library(portable=True).network_kernel_simd()


def test_the_1khz_seq_cnn_lstm1_equals_torch():
    _assert_close_to_torch(_network("seq_cnn_lstm1", 1000, 3, 100), 1000, 3, batch=1)


@pytest.mark.parametrize("weights, portable", [("float16", False), ("int8", False), ("int8", True)],
                         ids=["float16", "int8", "int8-portable"])
def test_reduced_weights_change_the_forecast_within_their_rounding_bound(weights, portable):
    """The 15936 x 100 Dense layer of the 1 kHz Seq CNN-LSTM 1 (linear output): every
    forecast moves by at most |W' - W| |h| + |W'| |h' - h| (h its input, computed by torch;
    h' what the kernel multiplies: h itself, or for int8 h rounded to the step max |h| /
    input_levels), and does move."""
    model = _network("seq_cnn_lstm1", 1000, 3, 100, output_activation="linear")
    x = _inputs(1, 1000, 3)
    with torch.no_grad():
        h = model.features(torch.from_numpy(x)).double().numpy()[0]
        expected = model(torch.from_numpy(x)).numpy()[0]
    weight = model.out.weight.detach().double().numpy()
    _, _, stored = quantised_weights(weight, weights)
    input_error = np.abs(h).max() / input_levels(h.size) / 2 if weights == "int8" else 0.0
    bound = np.abs(stored - weight) @ np.abs(h) + np.abs(stored).sum(axis=1) * input_error
    runner = CompiledRunner(model, 1000, 3, weights=weights, portable=portable)
    runner.input[:] = x
    change = np.abs(runner.run()[0] - expected)
    assert (change <= bound + FLOAT32_TOLERANCE * (1.0 + np.abs(expected).max())).all()
    assert change.max() > 3 * FLOAT32_TOLERANCE * np.abs(expected).max()   # beyond the float32 path's own error


def test_int8_sums_stay_inside_int32_at_the_largest_weights_and_inputs():
    """An int8 Dense layer of 140001 inputs (past the 133,000 where 127 levels would wrap; a
    padded quad) whose every weight and input is the largest of its format: the int32 sum is
    127 x input_levels x 140001, over 99 % of int32's range, so a wrong level count would
    wrap; the output equals torch's."""
    n = 140001
    levels = input_levels(n)
    assert levels < 127 and 0.99 * 2**31 < 127 * levels * n < 2**31
    model = _network("mlp", n, 1, 3, mlp_units=(8, 8))
    with torch.no_grad():
        model.hidden[0].weight.fill_(0.001)
        model.hidden[0].bias.zero_()
    x = np.full((1, n, 1), 1e-3, np.float32)
    with torch.no_grad():
        expected = model(torch.from_numpy(x)).numpy()
    runner = CompiledRunner(model, n, 1, weights="int8")
    runner.input[:] = x
    np.testing.assert_allclose(runner.run(), expected, rtol=0, atol=FLOAT32_TOLERANCE * (1 + np.abs(expected).max()))


@pytest.mark.parametrize("portable", [False, True], ids=["native", "portable"])
@pytest.mark.parametrize("weights", ["float32", "int8"])
@pytest.mark.parametrize("architecture, activation", [("mlp", "tanh"), ("seq_cnn_lstm1", "tanh"), ("cnn1", "relu")])
def test_a_nan_input_gives_nan_as_in_torch(architecture, activation, weights, portable):
    samples = 20001 if architecture == "mlp" else 400    # int8 where the first Dense layer is large
    options = {"mlp_units": (8, 8)} if architecture == "mlp" else {}
    model = _network(architecture, samples, 1, 3, activation=activation, **options)
    runner = CompiledRunner(model, samples, 1, weights=weights, portable=portable)
    runner.input[:] = 0.5
    runner.input[0, 7, 0] = np.nan
    with torch.no_grad():
        assert np.isnan(model(torch.from_numpy(runner.input)).numpy()).all()
    assert np.isnan(runner.run()).all()


# with the ops that keep rows: the Conv blocks, the first LSTM layer
STREAM_CASES = [("seq_cnn_lstm1", 200, 2, 20, {}, 2), ("seq_cnn_lstm2", 150, 1, 20, {"activation": "leaky_relu"}, 3),
                ("cnn1", 120, 3, 10, {}, 1), ("lstm1", 60, 2, 5, {}, 1)]


@pytest.mark.parametrize("portable", [False, True], ids=["native", "portable"])
@pytest.mark.parametrize("architecture, samples, channels, horizon, options, keeping", STREAM_CASES,
                         ids=[c[0] for c in STREAM_CASES])
def test_a_stream_reuses_its_rows_and_gives_the_same_bits(architecture, samples, channels, horizon, options,
                                                          keeping, portable):
    """Windows of one signal moved on by one sample per call, then a jump, a window with one
    old sample changed, and windows two samples apart: the reusing runner's forecasts equal
    the runner without reuse to the bit (and torch within FLOAT32_TOLERANCE), and it reused
    rows in every keeping op."""
    model = _network(architecture, samples, channels, horizon, **options)
    signal = _inputs(1, samples + 80, channels, seed=3)[0]
    reusing = CompiledRunner(model, samples, channels, portable=portable)
    plain = CompiledRunner(model, samples, channels, portable=portable, reuse=False)
    assert plain.reused() == [] and len(reusing.reused()) == keeping
    starts = list(range(0, 30)) + [55, 56, 57] + [58] + list(range(60, 80, 2))
    for n, start in enumerate(starts):
        window = signal[start:start + samples].copy()
        if n == 33:   # one old sample changed: not a moved-on window
            window[samples // 2] += 0.25
        for runner in (reusing, plain):
            runner.input[0] = window
        got, expected = reusing.run(), plain.run()
        assert np.array_equal(got, expected), f"window {n} (start {start})"
    with torch.no_grad():
        eager = model(torch.from_numpy(reusing.input)).numpy()
    assert np.abs(got - eager).max() <= FLOAT32_TOLERANCE * (1.0 + np.abs(eager).max())
    assert all(count >= 10 for count in reusing.reused()), reusing.reused()


FUSED_CASES = [("seq_cnn_lstm1", 200, 1, 20, {}), ("seq_cnn_lstm1", 200, 1, 20, WINDOW), ("lstm1", 60, 2, 5, {}),
               ("lstm1", 40, 1, 3, {"lstm_units": 20}), ("seq_cnn_lstm2", 150, 1, 20, {"activation": "sigmoid"})]


@pytest.mark.parametrize("portable", [False, True], ids=["native", "portable"])
@pytest.mark.parametrize("weights", ["float32", "float16"])
@pytest.mark.parametrize("architecture, samples, channels, horizon, options", FUSED_CASES,
                         ids=[f"{c[0]}-{c[4].get('scaling', 'minmax')}-{c[4].get('lstm_units', 32)}" for c in FUSED_CASES])
def test_an_lstm_feeding_its_dense_layer_in_one_op_gives_the_same_bits(architecture, samples, channels, horizon,
                                                                      options, weights, portable):
    """The fused op (each LSTM step's outputs added to the Dense sums right after the step)
    against the two ops one after the other, a batch of two and one window, and the fused
    program holds no separate Dense op after its last LSTM layer."""
    model = _network(architecture, samples, channels, horizon, **options)
    for batch in (2, 1):
        x = _inputs(batch, samples, channels, seed=5)
        fused, apart = (CompiledRunner(model, samples, channels, batch, weights=weights, portable=portable, fuse=f)
                        for f in (True, False))
        for runner in (fused, apart):
            runner.input[:] = x
        assert np.array_equal(fused.run(), apart.run())
        codes = fused._ops[:, 0].tolist()
        assert codes.count(6) == batch and codes.count(4) == apart._ops[:, 0].tolist().count(4) - 1   # one for all rows


def test_reuse_is_off_for_a_batch_and_for_window_scaled_networks():
    assert CompiledRunner(_network("seq_cnn_lstm1", 200, 1, 20), 200, 1, batch=2).reused() == []
    assert CompiledRunner(_network("seq_cnn_lstm1", 200, 1, 20, **WINDOW), 200, 1).reused() == []


def test_every_buffer_of_the_program_starts_on_a_cache_line():
    """Weights, inputs, outputs, scratch and states: 32-byte loads then never straddle two
    64-byte lines (the 1 kHz LSTM ran 30 % slower where numpy's 16-byte alignment left its
    weights)."""
    for weights in ("float32", "int8"):
        runner = CompiledRunner(_network("seq_cnn_lstm1", 1000, 3, 100), 1000, 3, weights=weights)
        addresses = [int(a) for a in runner._pointers.ravel() if a]
        assert addresses and all(a % 64 == 0 for a in addresses)
        assert runner.input.ctypes.data % 64 == 0


def test_scaled_parts_for_the_online_fine_tuning_equal_torch():
    model = ScaledParts(_network("mlp", 200, 1, 20, **WINDOW))
    runner = _assert_close_to_torch(model, 200, 1)
    assert runner.run().shape == (2, 2 + 20 + 500)


def test_y_networks_are_refused_naming_them():
    model = build_network(NetworkSettings("y_cnn_lstm1"), 200, 1, 20)
    with pytest.raises(CompiledUnsupported, match="YNet.*Y networks are not supported"):
        CompiledRunner(model, 200, 1)


def test_a_y_network_asked_of_the_compiled_engine_warns_and_runs_onnxruntime():
    from tremor_networks.inference import OnnxRuntimeRunner, batch_runner

    model = build_network(NetworkSettings("y_cnn_lstm1"), 200, 1, 20).eval()
    with pytest.warns(RuntimeWarning, match="ONNX Runtime \\(float32\\) instead of the compiled engine: .*Y networks"):
        runner = batch_runner(model, 200, 1, engine="compiled")
    assert isinstance(runner, OnnxRuntimeRunner)
    x = _inputs(1, 200, 1)
    runner.input[:] = x
    with torch.no_grad():
        np.testing.assert_allclose(runner.run(), model(torch.from_numpy(x)).numpy(), rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", ["inloop_corpus_mlp", "inloop_S4"])
def test_the_default_engine_forecasts_as_torch_with_each_shipped_model(name):
    """The predictor's default in-loop engine on the shipped checkpoints: every forecast of
    a 3 s tremor (the window-scaled MLP with its residual, and the min-max Seq CNN-LSTM 1)
    within ``FLOAT32_TOLERANCE`` of the same checkpoint run by eager torch."""
    from predictor_fmu.predictor import TremorHistory
    from tremor_networks.forecaster import NetworkForecast
    from tremor_networks.inference import DEFAULT_ENGINE
    from tremor_networks.models import resolve_model

    default = NetworkForecast(resolve_model(name), 0.005, 28, axes="both")
    assert default.engine == DEFAULT_ENGINE == "compiled" and isinstance(default._runner, CompiledRunner)
    reference = NetworkForecast(resolve_model(name), 0.005, 28, axes="both", engine="torchscript")
    reference._runner = _EagerRunner(reference.checkpoint.build_model().eval(), reference._runner.input)
    t = 0.005 * np.arange(600)
    tremor = (0.08 * np.sin(2 * np.pi * 4.7 * t) + 0.02 * np.sin(2 * np.pi * 9.1 * t + 0.4)
              + 0.003 * np.random.default_rng(2).standard_normal(t.size))
    history = TremorHistory(400, 2)
    largest = 0.0
    for i, value in enumerate(tremor):
        history.push([0.5 * value, value])
        if i >= 199 and i % 10 == 0:
            got, want = default.forecast(history).copy(), reference.forecast(history)
            largest = max(largest, float(np.abs(got - want).max() / (1.0 + np.abs(want).max())))
    assert largest <= FLOAT32_TOLERANCE, largest


class _EagerRunner:
    """A runner (``inference``'s interface) by eager torch: the reference."""

    def __init__(self, model, buffer):
        self.model, self.input = model, buffer

    def run(self):
        with torch.no_grad():
            return self.model(torch.from_numpy(self.input)).numpy()


def test_without_a_compiler_the_engine_warns_and_runs_onnxruntime(monkeypatch, tmp_path):
    from tremor_networks.inference import OnnxRuntimeRunner, batch_runner

    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("TREMORCOSIM_CACHE", str(tmp_path / "cache"))
    load_library.cache_clear()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            runner = batch_runner(_network("lstm1", 40, 1, 5), 40, 1, engine="compiled", weights="float16")
        assert isinstance(runner, OnnxRuntimeRunner)
        assert any("ONNX Runtime (float32) instead of the compiled engine" in str(w.message)
                   and "no-such-compiler" in str(w.message) for w in caught)
    finally:
        load_library.cache_clear()


def test_unknown_weights_are_refused_naming_the_compiled_formats():
    with pytest.raises(ValueError, match="float32, float16, int8 for the compiled engine, got 'rank8'"):
        CompiledRunner(_network("lstm1", 40, 1, 5), 40, 1, weights="rank8")
