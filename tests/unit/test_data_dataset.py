"""The training dataset: chronological splits, scaling from the training part only, windows."""
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_data.dataset import MinMaxScaler, TremorDataset, WindowSettings
from tremor_data.preprocessing import ProcessedRecord

RATE = 1000.0
DURATION_S = 20.0


def processed_with_a_wider_test_part() -> ProcessedRecord:
    """Channels whose last 20 % (the test part) span a larger range than the rest, and whose
    validation part (16-80 % of the way) is wider than the training part."""
    t = np.arange(int(DURATION_S * RATE)) / RATE
    n = t.size
    amplitude = np.where(t < 0.64 * DURATION_S, 1.0, np.where(t < 0.8 * DURATION_S, 2.0, 5.0))
    wave = np.sin(2 * np.pi * 5.0 * t)
    channels = {"emg_flexor": 1e-4 * (1.5 + amplitude * wave), "emg_extensor": 1e-4 * (1.5 - amplitude * wave),
                "angle_fe": 0.01 * amplitude * wave + 0.002, "angle_rud": 0.003 * amplitude * np.cos(2 * np.pi * 5 * t)}
    assert all(x.size == n for x in channels.values())
    return ProcessedRecord(subject="L1", condition="parkinson", source=Path("L1.csv"), rate_hz=RATE, t=t,
                           channels=channels)


@pytest.fixture(scope="module")
def processed():
    return processed_with_a_wider_test_part()


def test_no_leakage_scaler_comes_from_the_training_part_only(processed):
    ds = TremorDataset(processed)
    first, stop = ds.bounds["train"]
    assert (first, stop) == (0, int(0.64 * processed.t.size))
    for name in ("emg_flexor", "emg_extensor", "angle_fe"):
        train = processed.channels[name][:stop]
        assert_allclose([ds.scaler.low[name], ds.scaler.high[name]], [train.min(), train.max()], rtol=1e-12)
    # the wider validation and test parts leave 0..1 (they were not seen by the scaler)
    train_x = ds.split("train").inputs
    assert train_x.min() >= -1e-6 and train_x.max() <= 1 + 1e-6
    assert ds.split("validation").inputs.max() > 1.4
    test = ds.split("test")
    assert test.inputs.max() > 2.5 and test.inputs.min() < -1.5
    assert test.targets.max() > 2.5


def test_splits_are_chronological_80_20_then_80_20(processed):
    ds = TremorDataset(processed)
    n = processed.t.size
    assert ds.bounds == {"train": (0, 12800), "validation": (12800, 16000), "test": (16000, n)}
    previous_end = -np.inf
    for name in ("train", "validation", "test"):
        split = ds.split(name)
        first, stop = ds.bounds[name]
        # windows stay inside their part: first input at or after its start, last target before its end
        assert split.t_start[0] == processed.t[first] and split.t_start[0] > previous_end
        assert split.t_forecast[-1] + (ds.output_samples - 1) / RATE <= processed.t[stop - 1] + 1e-9
        previous_end = processed.t[stop - 1]
        assert len(split) == stop - first - ds.input_samples - ds.output_samples + 1


def test_windows_hold_past_inputs_and_future_targets(processed):
    ds = TremorDataset(processed, WindowSettings(stride=7))
    split = ds.split("validation")
    k = 11
    start = ds.bounds["validation"][0] + 7 * k
    assert split.inputs.shape[1:] == (1000, 3) and split.targets.shape[1:] == (100, 1)
    assert split.inputs.dtype == np.float32 and not split.inputs.flags.writeable
    expected_in = np.column_stack([ds.scaler.transform(c, processed.channels[c][start:start + 1000])
                                   for c in ("emg_flexor", "emg_extensor", "angle_fe")])
    expected_out = ds.scaler.transform("angle_fe", processed.channels["angle_fe"][start + 1000:start + 1100])
    assert_allclose(split.inputs[k], expected_in, rtol=1e-6, atol=1e-6)
    assert_allclose(split.targets[k, :, 0], expected_out, rtol=1e-6, atol=1e-6)
    assert_allclose(split.t_forecast[k] - split.t_start[k], 1.0)
    # back to radians through the stored scaler
    assert_allclose(ds.scaler.inverse("angle_fe", split.targets[k, :, 0]),
                    processed.channels["angle_fe"][start + 1000:start + 1100], atol=1e-8)


def test_in_loop_rate_and_own_lengths(processed):
    slow_t = processed.t[::5]
    slow = ProcessedRecord("L1", "parkinson", Path("L1.csv"), 200.0, slow_t,
                           {k: v[::5] for k, v in processed.channels.items()})
    ds = TremorDataset(slow, WindowSettings(input_s=1.0, output_s=0.1, targets=("angle_fe", "angle_rud")))
    assert (ds.input_samples, ds.output_samples, ds.rate_hz) == (200, 20, 200.0)
    assert ds.split("train").targets.shape[1:] == (20, 2)


def test_torch_dataset_gives_float32_tensors(processed):
    import torch
    from torch.utils.data import DataLoader

    ds = TremorDataset(processed, WindowSettings(stride=50))
    torch_ds = ds.torch_dataset("train")
    x, y = next(iter(DataLoader(torch_ds, batch_size=8, shuffle=False)))
    assert x.shape == (8, 1000, 3) and y.shape == (8, 100, 1) and x.dtype == torch.float32
    assert_allclose(x[3].numpy(), ds.split("train").inputs[3])
    assert len(torch_ds) == len(ds.split("train"))
    with pytest.raises(IndexError, match="window 9999 out of range"):
        torch_ds[9999]


def test_scaler_round_trips_through_a_dict(processed):
    scaler = TremorDataset(processed).scaler
    again = MinMaxScaler.from_dict(scaler.to_dict())
    assert_allclose(again.transform("angle_fe", [0.0]), scaler.transform("angle_fe", [0.0]))
    with pytest.raises(ValueError, match="channel 'flat' is constant"):
        MinMaxScaler.fit({"flat": np.ones(10)})


def test_bad_window_settings(processed):
    problems = WindowSettings(input_s=0.0, stride=0, test_fraction=0.9, inputs=("emg", "angle_fe")).validate()
    assert len(problems) == 4
    assert "inputs: unknown channel 'emg'; channels: emg_flexor, emg_extensor, angle_fe, angle_rud, tau_tremor_rud, tau_tremor_fe" in problems
    with pytest.raises(SettingsError, match="unknown option 'horizon'"):
        WindowSettings.from_mapping({"horizon": 0.1})
    with pytest.raises(SettingsError, match="the test part holds 4000 samples .*fewer than one window of 5100"):
        TremorDataset(processed, WindowSettings(input_s=5.0))
