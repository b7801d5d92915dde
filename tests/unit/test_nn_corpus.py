"""The corpus of the in-loop networks: splits by subject, the held-out families outside the
training ranges; the window-scaled network: the forecast scales and shifts with its input,
and a least-squares linear predictor forecasts sinusoids exactly (x[n+1] = 2 cos(w) x[n] -
x[n-1] is linear in the past)."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from cosim_common.settings import SettingsError
from tremor_networks import NetworkSettings
from tremor_networks.architectures import build_network, fit_linear_predictor
from tremor_networks.corpus import CorpusSettings, build_corpus, windows

SMALL = CorpusSettings(duration_s=6.0, train_subjects=3, validation_subjects=1, test_subjects=1, harmonic_series=4,
                       replay=False, seed=3)


@pytest.fixture(scope="module")
def corpus():
    return build_corpus(SMALL)


def test_splits_are_by_subject_and_hold_the_loop_tremors(corpus):
    subjects = {split: set(corpus.subjects(split)) for split in ("train", "validation", "test", "heldout")}
    for a in subjects:
        for b in subjects:
            if a < b:
                assert not subjects[a] & subjects[b], (a, b)
    assert {"S4", "S5", "harmonic-loop"} <= subjects["test"]
    assert {"S1", "S2", "S3"} <= subjects["train"]
    # the training recordings of S1..S3 are other recordings than the loop's (other seeds)
    train_seeds = {s.subject: s.info["seed"] for s in corpus.of("train", "physiological")}
    assert train_seeds["S1"] != 1 and train_seeds["S3"] != 3


def test_amplitude_families_lie_outside_the_training_range(corpus):
    train_rms = [s.info["tremor_rms_Nm"] for s in corpus.of("train")]
    assert SMALL.rms_low <= min(train_rms) and max(train_rms) <= SMALL.rms_high
    low = [s for s in corpus.of("heldout") if "x0.25" in s.name]
    high = [s for s in corpus.of("heldout") if "x4" in s.name]
    assert low and high
    assert all(0.25 * SMALL.rms_low <= s.info["tremor_rms_Nm"] < SMALL.rms_low for s in low)
    assert all(SMALL.rms_high < s.info["tremor_rms_Nm"] <= 4 * SMALL.rms_high for s in high)
    # the clean series carries that RMS (voluntary motion adds to it, never removes)
    for s in low + high:
        assert np.std(s.clean) >= 0.99 * s.info["tremor_rms_Nm"]


def test_windows_never_cross_two_series(corpus):
    series = corpus.of("train")[:2]
    x, y = windows(series, 40, 10, stride=7)
    per_series = sum((s.clean.size - 50) // 7 + 1 for s in series)
    assert x.shape == (per_series, 40) and y.shape == (per_series, 10)
    first = series[0]
    np.testing.assert_array_equal(x[1], first.observed[7:47])
    np.testing.assert_array_equal(y[1], first.clean[47:57])


def test_corpus_round_trips_through_its_file(tmp_path, corpus):
    from tremor_networks.corpus import TremorCorpus

    again = TremorCorpus.load(corpus.save(tmp_path / "c.npz"))
    assert again.card() == corpus.card()
    np.testing.assert_array_equal(again.series[3].observed, corpus.series[3].observed)


def test_bad_corpus_settings_are_all_named():
    with pytest.raises(SettingsError) as err:
        build_corpus(CorpusSettings(rate_hz=10.0, rms_low=0.5, rms_high=0.1))
    text = str(err.value)
    assert "rate_hz" in text and "rms_low" in text


def _window_net(arch="mlp", residual="linear", samples=40, horizon=6):
    torch.manual_seed(0)
    settings = NetworkSettings(arch, mlp_units=(16, 8), output_activation="linear", scaling="window",
                               residual=residual)
    model = build_network(settings, samples, 1, horizon)
    with torch.no_grad():   # a non-zero head and linear part, as after training
        for p in model.parameters():
            p.add_(0.1 * torch.randn_like(p))
    return model.eval()


@pytest.mark.parametrize("arch", ["mlp", "cnn1", "lstm1"])
def test_window_scaled_forecast_scales_and_shifts_with_the_input(arch):
    model = _window_net(arch)
    x = torch.randn(3, 40, 1)
    with torch.no_grad():
        y = model(x)
        for gain, offset in ((4.0, 0.0), (0.25, 0.3), (10.0, -2.0)):
            torch.testing.assert_close(model(gain * x + offset), gain * y + offset, rtol=1e-4, atol=1e-5)


def test_silent_window_forecasts_its_level():
    model = _window_net()
    with torch.no_grad():
        y = model(torch.full((1, 40, 1), 0.2))
    torch.testing.assert_close(y, torch.full((1, 6), 0.2), rtol=0, atol=1e-5)


def test_linear_predictor_forecasts_sinusoids_exactly():
    rng = np.random.default_rng(1)
    t = np.arange(46) * 0.005

    def sines(n):
        amplitude, phase, offset = rng.uniform(0.01, 1, n), rng.uniform(0, 2 * np.pi, n), rng.uniform(-1, 1, n)
        return offset[:, None] + amplitude[:, None] * np.sin(2 * np.pi * 5.0 * t[None] + phase[:, None])

    fit = sines(500)
    model = _window_net(residual="linear")
    with torch.no_grad():   # the network's share off: the linear predictor alone
        model.body.out.weight.zero_()
        model.body.out.bias.zero_()
    assert fit_linear_predictor(model, fit[:, :40], fit[:, 40:], ridge=1e-9) < 1e-8
    test = sines(20)
    with torch.no_grad():
        guess = model(torch.tensor(test[:, :40, None], dtype=torch.float32)).numpy()
    np.testing.assert_allclose(guess, test[:, 40:], atol=2e-4 * np.abs(test).max())


def test_window_scaling_needs_one_channel_and_a_linear_output():
    with pytest.raises(SettingsError) as err:
        NetworkSettings.from_mapping({"scaling": "window", "output_activation": "same"})
    assert "output_activation" in str(err.value)
    with pytest.raises(SettingsError, match="one channel"):
        build_network(NetworkSettings(scaling="window", output_activation="linear"), 200, 3, 20)
    with pytest.raises(SettingsError, match="residual"):
        NetworkSettings.from_mapping({"residual": "linear"})


def test_scaled_loss_adds_the_difference_terms_on_the_scaled_error():
    """eq. 2.11 on the error divided by each window's scale, against numpy."""
    from tremor_networks.corpus_training import CorpusTrainSettings, scaled_loss

    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(5, 12)).astype(np.float32), rng.normal(size=(5, 6)).astype(np.float32)
    s = rng.uniform(0.5, 2.0, (5, 1)).astype(np.float32)
    model = lambda z: torch.ones(z.shape[0], 6) * z[:, :6, 0]   # noqa: E731  the window's first samples
    e = (x[:, :6] - y) / s
    expected = np.mean(e**2) + 0.3 * np.mean(np.diff(e, 1, axis=1) ** 2) + 0.2 * np.mean(np.diff(e, 2, axis=1) ** 2)
    got = scaled_loss(model, *map(torch.from_numpy, (x, y, s)), 0.3, 0.2)
    np.testing.assert_allclose(float(got), expected, rtol=1e-5)
    np.testing.assert_allclose(float(scaled_loss(model, *map(torch.from_numpy, (x, y, s)))), np.mean(e**2), rtol=1e-5)
    problems = " ".join(CorpusTrainSettings(horizon=2, gamma1=0.1, rate_fan_in=-1).validate())
    assert "need a horizon of >= 3 samples" in problems and "rate_fan_in" in problems
