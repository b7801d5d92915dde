"""Settings of the networks and of their training (torch-free, so the command line and
checkpoint metadata can be checked without importing torch)."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from cosim_common.settings import ProblemList, setting, settings_from_mapping

# Command-line names of the appendix-A architectures, in the order of Table 2.1's list.
ARCHITECTURES = ("mlp", "cnn1", "lstm1", "seq_cnn_lstm1", "y_cnn_lstm1", "cnn2", "seq_cnn_lstm2", "y_cnn_lstm2")
DISPLAY_NAMES = {"mlp": "MLP", "cnn1": "CNN 1", "lstm1": "LSTM 1", "seq_cnn_lstm1": "Seq CNN-LSTM 1",
                 "y_cnn_lstm1": "Y CNN-LSTM 1", "cnn2": "CNN 2", "seq_cnn_lstm2": "Seq CNN-LSTM 2",
                 "y_cnn_lstm2": "Y CNN-LSTM 2"}
DEVICES = ("auto", "cpu", "cuda")
# activations of the Conv1D and Dense layers (Table 2.3); the LSTM cells keep tanh
ACTIVATIONS = ("tanh", "relu", "leaky_relu", "sigmoid")
# the final Dense layer: "same" = the layers' activation (the thesis's listings), "linear" = none
OUTPUT_ACTIVATIONS = ("same", "linear")
# where the input is scaled: "minmax" = outside, by the dataset's training constants (the thesis);
# "window" = inside the network, each window by its own mean and RMS (one-channel networks)
SCALINGS = ("minmax", "window")
# "linear": the network adds a correction to a linear predictor of the scaled window
RESIDUALS = ("none", "linear")


@dataclass
class NetworkSettings:
    """One appendix-A architecture and its layer sizes (the thesis's values by default)."""

    architecture: str = setting("seq_cnn_lstm1", "", f"one of {', '.join(ARCHITECTURES)}")
    conv_filters: tuple = setting((32, 64), "", "filters of the first and second Conv1D layer")
    kernel_size: int = setting(5, "", "Conv1D kernel length (valid padding), [1, 64] samples")
    pool_size: int = setting(2, "", "MaxPooling1D window, [1, 16] samples")
    lstm_units: int = setting(32, "", "units of every LSTM layer, [1, 1024]")
    mlp_units: tuple = setting((1000, 500), "", "hidden Dense layers of the MLP")
    dropout: float = setting(0.2, "1", "dropout after the first CNN block of the Y networks, [0, 1)")
    activation: str = setting("tanh", "", f"activation of the Conv1D and Dense layers (Table 2.3): "
                              f"{', '.join(ACTIVATIONS)}; the LSTM cells keep tanh")
    output_activation: str = setting("same", "", "final Dense layer: same (the layers' activation, as the "
                                     "listings) or linear (no saturation: the convolutional networks train)")
    batchnorm_momentum: float = setting(0.99, "1", "BatchNormalization momentum, Keras's convention (the moving "
                                        "statistics keep this share per batch), [0, 1): 0.9 settles them within a "
                                        "few dozen batches, where short runs evaluate with Keras's 0.99 unsettled")
    scaling: str = setting("minmax", "", "minmax (the dataset's training constants, outside the network) or "
                           "window (inside: each window by its own mean and RMS, so the forecast scales with "
                           "the input; one-channel networks whose input is their target)")
    residual: str = setting("none", "", "none, or linear: the network corrects a linear predictor of the "
                            "window (scaling window only)")

    @classmethod
    def from_mapping(cls, options: dict) -> "NetworkSettings":
        return settings_from_mapping(cls, options, "network settings")

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_choice("architecture", self.architecture, ARCHITECTURES)
        p.check_choice("activation", self.activation, ACTIVATIONS)
        p.check_choice("output_activation", self.output_activation, OUTPUT_ACTIVATIONS)
        p.check_range("batchnorm_momentum", self.batchnorm_momentum, 0.0, 1.0, "(-)", high_open=True)
        p.check_choice("scaling", self.scaling, SCALINGS)
        p.check_choice("residual", self.residual, RESIDUALS)
        if self.residual == "linear" and self.scaling != "window":
            p.append(f"residual 'linear' needs scaling 'window', got scaling {self.scaling!r}")
        if self.scaling == "window" and self.output_activation != "linear":
            p.append("scaling 'window' forecasts in the signal's unit, unbounded: output_activation must be "
                     f"'linear', got {self.output_activation!r}")
        for name, count in (("conv_filters", 2), ("mlp_units", 2)):
            value = getattr(self, name)
            if (not isinstance(value, tuple) or len(value) != count
                    or any(isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 100_000 for v in value)):
                p.append(f"{name} must be {count} whole numbers in [1, 100000], got {value!r}")
        p.check_integers(self, (("kernel_size", 1, 64, "samples"), ("pool_size", 1, 16, "samples"),
                                ("lstm_units", 1, 1024, "units")))
        p.check_range("dropout", self.dropout, 0.0, 1.0, "(-)", high_open=True)
        return p


@dataclass
class TrainSettings:
    """Training as section 2.4.1 (Adam, MSE, early stopping) plus eq. 2.11's weights."""

    learning_rate: float = setting(1e-3, "1", "Adam learning rate, (0, 1]")
    rate_fan_in: int = setting(1000, "", "a Dense layer with more inputs than this learns at learning_rate x "
                               "rate_fan_in / inputs (the 15936-input Dense layers of the convolutional networks "
                               "saturate or blow up at the full rate); 0: one rate for every layer (the thesis), "
                               "[0, 10**7]")
    max_epochs: int = setting(100, "", "most epochs, [1, 100000]")
    batch_size: int = setting(64, "", "windows per batch, [1, 65536]")
    patience: int = setting(7, "", "epochs without a lower validation loss before stopping, [1, 1000]")
    gamma1: float = setting(0.0, "1", "weight of the first-difference loss (eq. 2.9), [0, 1000]")
    gamma2: float = setting(0.0, "1", "weight of the second-difference loss (eq. 2.10), [0, 1000]")
    seed: int = setting(0, "", "seed of the initial weights, shuffling and dropout, [0, 2**32)")
    device: str = setting("auto", "", "auto (a GPU when present), cpu or cuda")

    @classmethod
    def from_mapping(cls, options: dict) -> "TrainSettings":
        return settings_from_mapping(cls, options, "training settings")

    def to_dict(self) -> dict:
        return asdict(self)

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_range("learning_rate", self.learning_rate, 0.0, 1.0, "(-)", low_open=True)
        p.check_integers(self, (("rate_fan_in", 0, 10**7, "inputs"), ("max_epochs", 1, 100_000, "epochs"), ("batch_size", 1, 65_536, "windows"),
                                ("patience", 1, 1000, "epochs"), ("seed", 0, 2**32 - 1)))
        p.check_range("gamma1", self.gamma1, 0.0, 1000.0, "(-)")
        p.check_range("gamma2", self.gamma2, 0.0, 1000.0, "(-)")
        p.check_choice("device", self.device, DEVICES)
        return p
