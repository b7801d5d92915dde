"""The eight networks of appendix A (Listings A.1-A.8) in torch, with Keras semantics.

Tensors are laid out as in Keras: inputs ``(batch, input_samples, n_inputs)``, outputs
``(batch, horizon)``. What "Keras semantics" means here, layer by layer:

* ``Conv1D(filters, 5, activation='tanh')``: valid padding, tanh applied before the
  ``BatchNormalization`` that follows it (Keras order), then ``MaxPooling1D(2)`` (floor).
* ``BatchNormalization``: Keras's epsilon 1e-3 and momentum 0.99 (torch momentum 0.01).
* ``LSTM(32, return_sequences=True)``: gates i, f, c, o as in Keras; Keras has one bias
  vector per layer, torch two (``bias_ih`` + ``bias_hh`` are only ever summed), so
  ``bias_hh`` is kept at zero and frozen: the same function and the same parameters as Keras.
* ``Flatten`` of a ``(time, channels)`` tensor is time-major, as Keras flattens.
* initial weights as Keras: Glorot-uniform kernels, orthogonal recurrent kernels, zero
  biases, LSTM forget-gate bias 1 (``unit_forget_bias``).
* Y networks (Listings A.7, A.8): the same window feeds a CNN branch (with Dropout(0.2)
  after its first block, ending in a linear ``Dense(horizon)``) and an LSTM branch (ending
  in ``Dense(horizon, tanh)``); both are concatenated into ``Dense(horizon, tanh)``.
* ``NetworkSettings.activation`` (Table 2.3) replaces tanh in every Conv1D and Dense layer
  (the LSTM cells keep tanh); ``leaky_relu`` has Keras's slope 0.2 (``activation='leaky_relu'``).

Beyond the listings (``NetworkSettings``; the defaults are the thesis's):

* ``output_activation='linear'`` drops the activation of the final Dense layer. With tanh
  there and one learning rate for every layer, the convolutional networks collapse: Adam
  moves each of the 15936 weights of that layer by about the learning rate per step, so its
  pre-activation jumps by up to 15936 x lr x |input| and the tanh saturates, where its
  gradient vanishes. Training scales that layer's rate by its fan-in
  (``TrainSettings.rate_fan_in``, ``tremor_networks.training``), and they train with the
  listings' tanh too.
* ``batchnorm_momentum`` (Keras's convention, 0.99 by default): the moving statistics that
  BatchNorm uses at evaluation keep 0.99 of themselves per batch, so after a hundred batches
  they are still 37 % their initial (0, 1): a short run of a convolutional network trains
  well and evaluates badly. 0.9 settles them within a few dozen batches.
* ``scaling='window'`` (one-channel networks whose input is their target): the network
  scales each window by its own mean ``m`` and RMS ``s`` about it, ``z = (x - m) / s``, and
  returns ``m + s y(z)``: the forecast scales and shifts with the input, so no amplitude is
  memorised, and a silent input (``s`` at the floor ``SCALE_FLOOR``) forecasts its mean.
  The appendix-A network is the body; its final Dense layer is the ``head`` (zero at the
  start).
* ``residual='linear'``: ``y(z) = L z + head(body(z))``, a linear predictor of the scaled
  window (fitted by least squares before training, ``fit_linear_predictor``) plus the
  network's correction. A linear predictor already forecasts a sum of narrow-band
  oscillations well a few steps ahead, at any amplitude and in any band (BMFLC is one with
  a fixed band); the network only has to learn what it misses (bursts, drift, modulation).

``parameter_counts`` reports parameters as Keras's ``model.summary()`` does: trainable
ones, and non-trainable ones (the BatchNorm moving mean and variance).
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from cosim_common.settings import ProblemList, SettingsError
from tremor_networks.settings import NetworkSettings

KERAS_BN_EPSILON = 1e-3
KERAS_LEAKY_SLOPE = 0.2   # tf.nn.leaky_relu's alpha (torch's default is 0.01)
SCALE_FLOOR = 1e-6        # signal unit (N*m): the smallest window RMS a window is divided by


def activation_module(name: str) -> nn.Module:
    """The activation ``name`` (``settings.ACTIVATIONS``) as a parameter-free module."""
    return {"tanh": nn.Tanh, "relu": nn.ReLU, "sigmoid": nn.Sigmoid,
            "leaky_relu": lambda: nn.LeakyReLU(KERAS_LEAKY_SLOPE)}[name]()


class ConvStack(nn.Module):
    """Conv1D(activation) -> BatchNorm -> MaxPool blocks; (batch, time, channels) in and out."""

    def __init__(self, n_inputs: int, filters: tuple[int, ...], kernel_size: int, pool_size: int,
                 dropout_after_first: float = 0.0, activation: str = "tanh", keras_momentum: float = 0.99):
        super().__init__()
        layers: list[nn.Module] = []
        channels = n_inputs
        for i, width in enumerate(filters):
            layers += [nn.Conv1d(channels, width, kernel_size), activation_module(activation),
                       nn.BatchNorm1d(width, eps=KERAS_BN_EPSILON, momentum=round(1.0 - keras_momentum, 12)),
                       nn.MaxPool1d(pool_size)]
            if i == 0 and dropout_after_first > 0:
                layers.append(nn.Dropout(dropout_after_first))
            channels = width
        self.layers = nn.Sequential(*layers)
        self.kernel_size, self.pool_size, self.out_channels = kernel_size, pool_size, channels
        self.n_blocks = len(filters)

    def out_samples(self, samples: int) -> int:
        for _ in range(self.n_blocks):
            samples = (samples - self.kernel_size + 1) // self.pool_size
        return samples

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x.transpose(1, 2)).transpose(1, 2)


class KerasLSTM(nn.Module):
    """Stacked ``LSTM(units, return_sequences=True)`` layers with Keras's single bias."""

    def __init__(self, n_inputs: int, units: int, layers: int):
        super().__init__()
        self.lstm = nn.LSTM(n_inputs, units, num_layers=layers, batch_first=True)
        self.units = units
        for name, p in self.lstm.named_parameters():
            if name.startswith("bias_hh"):
                # zero and frozen: Keras's one bias is bias_ih; see the module docstring
                nn.init.zeros_(p)
                p.requires_grad_(False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.lstm(x)[0]


class ForecastNet(nn.Module):
    """Listings A.1-A.6: optional CNN blocks, optional LSTM layers, Flatten, optional hidden
    Dense layers (the MLP), ``Dense(horizon)``, all with ``activation`` (the last one with
    ``output_activation``). ``features`` is everything before the final Dense layer."""

    def __init__(self, conv: ConvStack | None, lstm: KerasLSTM | None, flat_features: int,
                 hidden: tuple[int, ...], horizon: int, activation: str = "tanh", output_activation: str = "same"):
        super().__init__()
        self.conv, self.lstm = conv, lstm
        self.act = activation_module(activation)
        self.out_act = self.act if output_activation == "same" else nn.Identity()
        widths = (flat_features, *hidden)
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.out = nn.Linear(widths[-1], horizon)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        if self.conv is not None:
            x = self.conv(x)
        if self.lstm is not None:
            x = self.lstm(x)
        x = x.flatten(1)
        for layer in self.hidden:
            x = self.act(layer(x))
        return x

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out_act(self.out(self.features(x)))


class YNet(nn.Module):
    """Listings A.7, A.8: a CNN branch and an LSTM branch on the same window, concatenated;
    ``out`` (Dense(horizon) on the concatenation) is the final layer."""

    def __init__(self, conv: ConvStack, lstm: KerasLSTM, conv_features: int, lstm_features: int, horizon: int,
                 activation: str = "tanh", output_activation: str = "same"):
        super().__init__()
        self.conv, self.lstm = conv, lstm
        self.act = activation_module(activation)
        self.out_act = self.act if output_activation == "same" else nn.Identity()
        self.conv_out = nn.Linear(conv_features, horizon)   # linear, as Listing A.7 line 8
        self.lstm_out = nn.Linear(lstm_features, horizon)
        self.out = nn.Linear(2 * horizon, horizon)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        left = self.conv_out(self.conv(x).flatten(1))
        right = self.act(self.lstm_out(self.lstm(x).flatten(1)))
        return torch.cat([left, right], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out_act(self.out(self.features(x)))


class WindowScaledForecaster(nn.Module):
    """``scaling='window'`` (module docstring): ``body`` (a ``ForecastNet`` or ``YNet`` on
    the scaled window; its final Dense layer ``body.out`` is the head, zero at the start)
    and, with ``residual='linear'``, the linear predictor ``linear``. One channel in,
    ``(batch, horizon)`` out, in the input's unit."""

    def __init__(self, body: nn.Module, input_samples: int, horizon: int, residual: bool):
        super().__init__()
        self.body = body
        nn.init.zeros_(body.out.weight)
        nn.init.zeros_(body.out.bias)
        self.linear = nn.Linear(input_samples, horizon) if residual else None
        if self.linear is not None:
            nn.init.zeros_(self.linear.weight)
            nn.init.zeros_(self.linear.bias)

    def scaled_parts(self, x: torch.Tensor):
        """``(m, s, base, h)`` of windows ``x (batch, samples, 1)``: the forecast is
        ``m + s (base + body.out(h))``; ``m``, ``s`` (batch, 1), ``base`` (batch, horizon)
        the linear predictor's share in scaled units (zero without it), ``h`` the head's input."""
        m = x.mean(dim=1)
        deviation = x - m[:, None, :]
        s = torch.sqrt((deviation * deviation).mean(dim=1) + SCALE_FLOOR**2)
        z = deviation / s[:, None, :]
        h = self.body.features(z)
        base = self.linear(z[:, :, 0]) if self.linear is not None else torch.zeros_like(m)
        return m, s, base, h

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        m, s, base, h = self.scaled_parts(x)
        return m + s * (base + self.body.out(h))


class ScaledParts(nn.Module):
    """``WindowScaledForecaster.scaled_parts`` as one ``(batch, 2 + horizon + features)``
    output ``[m, s, base, h]``: what an engine runs when the predictor adapts the head online."""

    def __init__(self, model: WindowScaledForecaster):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        m, s, base, h = self.model.scaled_parts(x)
        return torch.cat([m, s, base.expand(-1, self.model.body.out.out_features), h], dim=1)


def fit_linear_predictor(model: WindowScaledForecaster, inputs: np.ndarray, targets: np.ndarray,
                         ridge: float = 1e-3) -> float:
    """Set ``model.linear`` to the least-squares linear predictor of the scaled windows
    (``inputs (n, samples)`` -> ``targets (n, horizon)`` in the signal's unit, each window
    scaled by its own mean and RMS as the model does), ridge ``ridge`` x the mean diagonal
    of the normal matrix; returns the mean squared error of the fit in scaled units."""
    x = np.asarray(inputs, dtype=np.float64)
    m = x.mean(axis=1, keepdims=True)
    s = np.sqrt(((x - m) ** 2).mean(axis=1, keepdims=True) + SCALE_FLOOR**2)
    z = (x - m) / s
    y = (np.asarray(targets, dtype=np.float64) - m) / s
    z1 = np.hstack([z, np.ones((z.shape[0], 1))])
    gram = z1.T @ z1
    gram += ridge * np.trace(gram) / gram.shape[0] * np.eye(gram.shape[0])
    coefficients = np.linalg.solve(gram, z1.T @ y)
    with torch.no_grad():
        model.linear.weight.copy_(torch.from_numpy(coefficients[:-1].T.astype(np.float32)))
        model.linear.bias.copy_(torch.from_numpy(coefficients[-1].astype(np.float32)))
    return float(np.mean((z1 @ coefficients - y) ** 2))


def build_network(settings: NetworkSettings, input_samples: int, n_inputs: int, horizon: int) -> nn.Module:
    """The network ``settings.architecture`` for windows of ``input_samples`` x ``n_inputs``
    predicting ``horizon`` samples, with Keras's initial weights (seed torch first)."""
    p = ProblemList(settings.validate())
    for name, value in (("input_samples", input_samples), ("n_inputs", n_inputs), ("horizon", horizon)):
        p.check_integer(name, value, 1)
    if settings.scaling == "window" and n_inputs != 1:
        p.append(f"scaling 'window' scales one channel, its target; got {n_inputs} input channels")
    p.raise_if_any("network settings")
    arch, s = settings.architecture, settings
    blocks = 2 if arch.endswith("2") else 1
    conv = lstm = None
    if arch in ("cnn1", "cnn2", "seq_cnn_lstm1", "seq_cnn_lstm2", "y_cnn_lstm1", "y_cnn_lstm2"):
        conv = ConvStack(n_inputs, s.conv_filters[:blocks], s.kernel_size, s.pool_size,
                         s.dropout if arch.startswith("y_") else 0.0, s.activation, s.batchnorm_momentum)
        conv_samples = conv.out_samples(input_samples)
        if conv_samples < 1:
            raise SettingsError([f"{arch} needs more than {input_samples} input samples: its {blocks} Conv1D "
                                 f"(kernel {s.kernel_size}) + MaxPool ({s.pool_size}) block(s) leave "
                                 f"{conv_samples}"], "network settings")
    if arch in ("lstm1", "seq_cnn_lstm1", "seq_cnn_lstm2", "y_cnn_lstm1", "y_cnn_lstm2"):
        lstm_in = conv.out_channels if arch.startswith("seq_") else n_inputs
        lstm = KerasLSTM(lstm_in, s.lstm_units, blocks)
    if arch.startswith("y_"):
        model = YNet(conv, lstm, conv_samples * conv.out_channels, input_samples * s.lstm_units, horizon,
                     s.activation, s.output_activation)
    elif arch == "mlp":
        model = ForecastNet(None, None, input_samples * n_inputs, s.mlp_units, horizon, s.activation,
                            s.output_activation)
    else:
        samples = conv_samples if conv is not None else input_samples
        width = s.lstm_units if lstm is not None else conv.out_channels
        model = ForecastNet(conv, lstm, samples * width, (), horizon, s.activation, s.output_activation)
    keras_initialise(model)
    if s.scaling == "window":
        model = WindowScaledForecaster(model, input_samples, horizon, s.residual == "linear")
    return model


def keras_initialise(model: nn.Module) -> None:
    """Keras's default initial weights (the module docstring lists them)."""
    for module in model.modules():
        if isinstance(module, (nn.Linear, nn.Conv1d)):
            nn.init.xavier_uniform_(module.weight)
            nn.init.zeros_(module.bias)
        elif isinstance(module, nn.LSTM):
            units = module.hidden_size
            for name, p in module.named_parameters():
                if name.startswith("weight_ih"):
                    nn.init.xavier_uniform_(p)
                elif name.startswith("weight_hh"):
                    nn.init.orthogonal_(p)
                elif name.startswith("bias_ih"):
                    with torch.no_grad():
                        p.zero_()
                        p[units:2 * units] = 1.0   # forget gate (i, f, c, o order)


def parameter_counts(model: nn.Module) -> dict[str, int]:
    """``trainable`` and ``non_trainable`` (BatchNorm moving statistics) parameters, as
    Keras counts them; the frozen zero LSTM ``bias_hh`` is not a Keras parameter."""
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    moving = sum(m.running_mean.numel() + m.running_var.numel()
                 for m in model.modules() if isinstance(m, nn.BatchNorm1d))
    return {"trainable": trainable, "non_trainable": moving, "total": trainable + moving}
