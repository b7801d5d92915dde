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
