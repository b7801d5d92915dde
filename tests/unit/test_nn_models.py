"""Shipped network checkpoints: resolution by name, and the in-loop model's contract."""
import pytest

from tremor_networks.models import MODELS_DIR, resolve_model, shipped_models


def test_a_name_resolves_to_the_shipped_checkpoint_and_a_typo_is_named():
    assert "inloop_S4" in shipped_models()
    assert resolve_model("inloop_S4") == MODELS_DIR / "inloop_S4.pt"
    with pytest.raises(FileNotFoundError, match="'inloop_S9' is neither a checkpoint file nor a shipped model"):
        resolve_model("inloop_S9")


def test_the_shipped_in_loop_model_serves_sensor_delays_up_to_40_ms():
    from tremor_networks.forecaster import NetworkForecast

    forecast = NetworkForecast(resolve_model("inloop_S4"), 0.005, 28)  # 20 steps + up to 8 of delay
    assert forecast.input_samples == 200


def test_the_corpus_model_forecasts_a_tremor_it_never_saw_and_scales_with_it():
    """The scenarios' network on a clean 4.4 + 8.8 Hz tremor (no corpus series has these
    exact components), 174 forecasts: less than half hold's error one step ahead, R^2 above
    0.88 at 100 ms, and the forecast of the tremor x10 ten times the forecast (the window
    scaling): an independent check of its card."""
    import numpy as np

    from predictor_fmu.predictor import TremorHistory
    from tremor_networks.forecaster import NetworkForecast

    forecast = NetworkForecast(resolve_model("inloop_corpus_mlp"), 0.005, 28, axes="both")
    t = 0.005 * np.arange(400)
    tremor = 0.05 * np.sin(2 * np.pi * 4.4 * t) + 0.015 * np.sin(2 * np.pi * 8.8 * t + 1.0)
    history = TremorHistory(400, 2)
    errors = {"network k=1": [], "hold k=1": [], "network k=20": [], "hold k=20": []}
    for i, value in enumerate(tremor[:372]):
        history.push([value, 10.0 * value])
        if i < 199:
            continue
        guess = forecast.forecast(history)
        np.testing.assert_allclose(guess[:, 1], 10.0 * guess[:, 0], rtol=1e-4, atol=1e-6)
        for k in (1, 20):
            errors[f"network k={k}"].append(guess[k - 1, 0] - tremor[i + k])
            errors[f"hold k={k}"].append(value - tremor[i + k])
    rms = {name: float(np.sqrt(np.mean(np.square(e)))) for name, e in errors.items()}
    assert rms["network k=1"] < 0.5 * rms["hold k=1"], rms
    assert rms["network k=20"] < 0.35 * min(rms["hold k=20"], np.std(tremor)), rms   # R2 > 0.88 at 100 ms
