"""The ``compiled`` inference engine: a whole network's batch-1 forward pass in one call of
``network_kernel.c``, built with the system's C compiler at first use for this processor
(``-march=native``: AVX2, FMA and F16C where it has them) and cached
(``cosim_common.compiled``), called through ctypes.

What it runs: the appendix-A networks made of Conv1D blocks, LSTM layers and Dense layers in
sequence (``architectures.ForecastNet``: MLP, CNN 1/2, LSTM 1, Seq CNN-LSTM 1/2), alone or
inside the window scaling with its linear residual (``WindowScaledForecaster``), and the
parts the online fine-tuning reads (``ScaledParts``). The Y networks (two branches) are not
supported: ``CompiledUnsupported`` names them. The model is read once at construction
(evaluation mode: BatchNorm folded into a scale and shift, Dropout off) and packed for the
kernel; later changes to the torch model are not seen.

Weights (``COMPILED_WEIGHTS``) of the large Dense layers (``INT8_MIN_WEIGHTS`` or more
weights; the Conv, LSTM, small Dense layers and the residual's linear predictor stay
float32):

* ``float32``: the exact path, equal to torch within ``FLOAT32_TOLERANCE`` of the output's
  size (tests/unit/test_nn_compiled.py): sums in another order, and tanh / sigmoid by a
  polynomial of exp good to about 2e-7;
* ``float16``: IEEE half precision, converted to float32 on the fly (F16C); half the bytes,
  each weight within 2^-11 of itself;
* ``int8``: one scale per output unit (the largest |weight| / 127), weights rounded to the
  nearest multiple; a quarter of the bytes, each weight within half a step. The layer's
  input is quantised per call to int8 with one scale, the largest |input| /
  ``input_levels(n_in)`` (127, or fewer where 127 x levels x n_in would leave int32: past
  133,000 inputs), each input within half a step, as ONNX Runtime's dynamic quantisation
  does; the products are summed exactly in int32 by AVX2's byte multiply-adds (the input's
  magnitudes times the weights given its signs), four inputs per 32-bit lane.

Along a stream (batch 1, no window scaling; ``CompiledRunner``'s ``reuse``, on by default):
each Conv block and the first LSTM layer keep, for the last input of each phase (one per
sample of the MaxPools before them), the rows that depend on one input row each (a Conv
position's normalised output, an LSTM step's input projection); an input equal to a kept
one moved on by one sample, compared bit for bit, reuses them and computes only its newest
row, by the same sums: the same result to the bit. The 1 kHz Seq CNN-LSTM 1 then runs only
its LSTM recurrence and the Dense layer in full each call.

An LSTM layer and the Dense layer its flattened output feeds (float32 or float16 weights)
run as one op (``CompiledRunner``'s ``fuse``, on by default): each step's outputs are added
to the Dense sums right after the step, in the flattened order, so each output is the same
chain of sums as in a separate pass (the same result to the bit), and the Dense weights are
read while the recurrence waits on itself.

``KernelBuildError``: no compiler or a failing build; ``inference.batch_runner`` then falls
back to ONNX Runtime with a warning.
"""
from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import numpy as np

from cosim_common.compiled import NATIVE_FLAG, SHARED_FLAGS, build_library

SOURCE = Path(__file__).with_name("network_kernel.c")
COMPILED_WEIGHTS = ("float32", "float16", "int8")
INT8_MIN_WEIGHTS = 65_536       # weights of a Dense layer worth a smaller format (memory-bound at batch 1)
FLOAT32_TOLERANCE = 2e-5        # largest |compiled - torch| / (1 + largest |torch output|), tested
_OP_INTS = _OP_POINTERS = 8
_OP_WINDOW, _OP_CONV, _OP_LSTM, _OP_DENSE, _OP_COMBINE, _OP_LSTM_DENSE = 1, 2, 3, 4, 5, 6
_FORMAT_CODES = {"float32": 0, "float16": 1, "int8": 2}
_INT32_MAX, _INT8_MAX = 2**31 - 1, 127
_MAX_STORES, _HEADER_FLOATS, _REUSED = 4, 16, 14   # network_kernel.c's MAX_STORES, StoreHeader and its reused
_ALIGNMENT = 64   # bytes, a cache line: where every buffer of the kernel starts
_CHUNKS = (64, 32, 16, 8)       # outputs per pass of the kernel, largest first (network_kernel.c)


class KernelBuildError(RuntimeError):
    """The network kernel could not be built or loaded."""


class CompiledUnsupported(ValueError):
    """A network the compiled engine does not run (the message names the part)."""


@functools.lru_cache(maxsize=2)
def load_library(portable: bool = False) -> ctypes.CDLL:
    """The network kernel, built first if needed; ``portable``: without ``-march=native``
    (plain C loops, the C library's expf / tanhf: the reference the vector path is tested
    against). Raises ``KernelBuildError``."""
    flags = SHARED_FLAGS if portable else (*SHARED_FLAGS, NATIVE_FLAG)
    library = build_library(SOURCE, flags, KernelBuildError)
    library.network_run.argtypes = [ctypes.c_void_p, ctypes.c_int32, ctypes.c_void_p]
    library.network_run.restype = ctypes.c_int
    library.network_kernel_simd.restype = ctypes.c_int
    return library


def _padded(n: int) -> int:
    return -(-n // 8) * 8


def _zeros(shape, dtype=np.float32) -> np.ndarray:
    """Zeros starting on a cache line (``_ALIGNMENT``): numpy's 16-byte alignment lets every
    other 32-byte load of the kernel straddle two lines (measured: the 1 kHz LSTM 220 against
    170 us, depending on where its weights happened to land)."""
    dtype = np.dtype(dtype)
    size = int(np.prod(shape)) * dtype.itemsize
    raw = np.zeros(size + _ALIGNMENT, np.uint8)
    start = -raw.ctypes.data % _ALIGNMENT
    return raw[start:start + size].view(dtype).reshape(shape)


def _aligned(array: np.ndarray) -> np.ndarray:
    """``array`` as a C-contiguous array starting on a cache line (a copy where it does not)."""
    array = np.ascontiguousarray(array)
    if array.ctypes.data % _ALIGNMENT == 0:
        return array
    out = _zeros(array.shape, array.dtype)
    out[...] = array
    return out


def _chunk_widths(n_pad: int) -> list[int]:
    """The widths of the kernel's chunks over ``n_pad`` (a multiple of 8) outputs, in order:
    as many of 64 as fit, then at most one each of 32, 16, 8."""
    widths = [_CHUNKS[0]] * (n_pad // _CHUNKS[0])
    rest = n_pad % _CHUNKS[0]
    return widths + [w for w in _CHUNKS[1:] if rest & w]


def _column_blocks(weight_t: np.ndarray, dtype, rows: int) -> list[np.ndarray]:
    """``weight_t (n_in, n_out)`` in ``dtype``, padded with zero rows to ``rows`` and zero columns
    to a multiple of 8, cut into the kernel's chunks of columns."""
    n_in, n_out = weight_t.shape
    padded = np.zeros((rows, _padded(n_out)), dtype=dtype)
    padded[:n_in, :n_out] = weight_t
    edges = np.cumsum([0, *_chunk_widths(padded.shape[1])])
    return [padded[:, start:stop] for start, stop in zip(edges[:-1], edges[1:])]


def pack_columns(weight_t: np.ndarray, dtype) -> np.ndarray:
    """``weight_t (n_in, n_out)`` padded with zero columns to a multiple of 8 and stored as the
    kernel reads it: for each chunk of 64, 32, 16, 8 columns (largest first), its (n_in, width)
    block row-major."""
    blocks = _column_blocks(np.asarray(weight_t, np.float64), np.float64, weight_t.shape[0])
    return _aligned(np.concatenate([block.ravel() for block in blocks]).astype(dtype))


def pack_quads(weight_t: np.ndarray) -> np.ndarray:
    """Int8 ``weight_t (n_in, n_out)`` as ``network_kernel.c``'s ``matmul_q`` reads it: zero rows
    to a multiple of 4, zero columns to a multiple of 8, and each chunk of columns (as
    ``pack_columns``) stored [quad of inputs][column][4]."""
    blocks = _column_blocks(weight_t, np.int8, _quad_padded(weight_t.shape[0]))
    return _aligned(np.concatenate([block.reshape(-1, 4, block.shape[1]).transpose(0, 2, 1).ravel()
                                    for block in blocks]))


def _quad_padded(n: int) -> int:
    return -(-n // 4) * 4


def input_levels(n_in: int) -> int:
    """The largest |quantised input| of an int8 Dense layer with ``n_in`` inputs (rounded up to
    a multiple of 4): int8 weights times inputs this large sum inside int32
    (network_kernel.c's ``input_levels``)."""
    return min(_INT8_MAX, _INT32_MAX // (_INT8_MAX * max(1, _quad_padded(n_in))))


def _vector(values, n: int, fill: float = 0.0) -> np.ndarray:
    out = _zeros(_padded(n))
    out[:] = fill
    out[:len(values)] = values
    return out


def quantised_weights(weight: np.ndarray, weights: str):
    """``weight (n_out, n_in)`` in ``weights`` (``COMPILED_WEIGHTS``) as the kernel reads it:
    ``(packed, scale)``, scale (n_out,) for int8, else None; and the float64 weights it
    stands for (what the tests bound the forecast's change by)."""
    w = np.asarray(weight, dtype=np.float64)
    if weights == "float32":
        return pack_columns(w.T, np.float32), None, w.astype(np.float32).astype(np.float64)
    if weights == "float16":
        half = w.astype(np.float16)
        if not np.isfinite(half).all():
            raise CompiledUnsupported("float16 weights: a weight exceeds float16's range (65504)")
        return pack_columns(w.T, np.float16).view(np.uint16), None, half.astype(np.float64)
    scale = np.abs(w).max(axis=1) / _INT8_MAX
    scale[scale == 0] = 1.0
    q = np.clip(np.rint(w / scale[:, None]), -_INT8_MAX, _INT8_MAX)
    return pack_quads(q.T.astype(np.int8)), scale.astype(np.float32), q * scale.astype(np.float32)[:, None]


class _Program:
    """Ops, buffers and weights for ``network_kernel.c``'s ``network_run``."""

    def __init__(self):
        self.ints: list[list[int]] = []
        self.buffers: list[list] = []
        self.keep: list[np.ndarray] = []
        self.states: list[np.ndarray] = []   # the reusing ops' states (their StoreHeader first)

    def add(self, ints, buffers) -> None:
        arrays = [b for b in buffers if b is not None]
        for b in arrays:
            if not b.flags.c_contiguous:
                raise ValueError("kernel buffers must be C-contiguous")
        self.keep += arrays
        self.ints.append(list(ints) + [0] * (_OP_INTS - len(ints)))
        self.buffers.append([None if b is None else b.ctypes.data for b in buffers]
                            + [None] * (_OP_POINTERS - len(buffers)))


_ACTIVATIONS = {"Identity": 0, "Tanh": 1, "ReLU": 2, "Sigmoid": 3, "LeakyReLU": 4}


def _activation_code(module) -> int:
    from tremor_networks.architectures import KERAS_LEAKY_SLOPE

    name = type(module).__name__
    if name not in _ACTIVATIONS:
        raise CompiledUnsupported(f"the compiled engine has no activation {name}")
    if name == "LeakyReLU" and module.negative_slope != KERAS_LEAKY_SLOPE:
        raise CompiledUnsupported(f"LeakyReLU slope {module.negative_slope} (the kernel's is {KERAS_LEAKY_SLOPE})")
    return _ACTIVATIONS[name]


def _float(tensor) -> np.ndarray:
    return tensor.detach().double().numpy()


class CompiledRunner:
    """A runner (``inference``'s interface: ``input`` the float32 buffer to fill, ``run()``
    the ``(batch, outputs)`` float32 result, reused by the next call) of ``model`` on the
    compiled kernel; ``weights`` of its large Dense layers (module docstring); ``portable``
    the build without processor-specific instructions; ``reuse`` (batch 1, no window
    scaling): keep the rows of the Conv blocks and of the first LSTM layer's input
    projections that depend on one input row each, and when the next input is a kept one
    moved on by one sample (a stream's next window, compared bit for bit) compute only the
    new ones: the same result to the bit (``network_kernel.c``, reuse along a stream);
    ``fuse``: an LSTM layer whose output feeds a Dense layer of float32 or float16 weights adds
    each step's outputs to that layer's sums right after the step, the same sums in the same
    order: the same result to the bit, with the Dense's weights read while the recurrence waits
    on itself (False: two ops, one after the other)."""

    def __init__(self, model, input_samples: int, n_inputs: int, batch: int = 1, weights: str = "float32",
                 portable: bool = False, reuse: bool = True, fuse: bool = True):
        if weights not in COMPILED_WEIGHTS:
            raise ValueError(f"weights must be one of {', '.join(COMPILED_WEIGHTS)} for the compiled engine, "
                             f"got {weights!r}")
        self._library = load_library(portable)
        self.weights = weights
        self.vectorised = bool(self._library.network_kernel_simd())
        self._layers = _layers(model.eval(), input_samples, n_inputs, weights)
        width = self._layers["outputs"]
        self.input = _zeros((batch, input_samples, n_inputs))
        self._output = _zeros((batch, _padded(width)))
        self._view = self._output[:, :width]
        program = _Program()
        self._build(program, batch, reuse and batch == 1 and self._layers["window"] is None, fuse)
        self._keep = program.keep
        self._states = program.states
        self._ops = np.array(program.ints, dtype=np.int32)
        self._pointers = np.array([[0 if a is None else a for a in row] for row in program.buffers], dtype=np.uintp)
        self._run = functools.partial(self._library.network_run, self._ops.ctypes.data, len(program.ints),
                                      self._pointers.ctypes.data)

    def _build(self, program: _Program, batch: int, reuse: bool, fuse: bool) -> None:
        """The ops layer by layer: the Conv, LSTM and window ops once per row, each Dense op
        once for every row (two rows per pass over its weights). Buffers are (batch, n).
        ``reuse``: the Conv blocks and the first LSTM layer keep their rows (``stores``: the
        phases of their input, one per sample of the MaxPools before them). ``fuse``: an LSTM
        layer and the float32 or float16 Dense layer after it, one op per row."""
        stores = 1 if reuse else 0
        layers = self._layers
        rows = range(batch)
        x = self.input.reshape(batch, -1)
        window = layers["window"]
        if window is not None:
            z, ms = _zeros(x.shape), _zeros((batch, 2))
            for r in rows:
                program.add([_OP_WINDOW, x.shape[1]], [x[r], z[r], ms[r]])
            x = z
        body = layers["body"]
        fed = set()   # the Dense layers an LSTM op computes

        def dense_output(k: int, spec: dict) -> np.ndarray:   # the last op's is the runner's output
            final = k == len(body) - 1 and window is None
            return self._output if final else _zeros((batch, _padded(spec["n_out"])))

        for k, (kind, spec) in enumerate(body):
            if k in fed:
                continue
            if kind == "conv":
                out = _zeros((batch, spec["T_out"] * spec["C_out"]))
                scratch = _zeros(spec["T_out"] * spec["pool"] * spec["C_pad"])
                state = _state(stores, spec["T_in"] * spec["C_in"], spec["T_out"] * spec["pool"] * spec["C_pad"])
                for r in rows:
                    program.add([_OP_CONV, spec["T_in"], spec["C_in"], spec["C_out"], spec["C_pad"], spec["K"],
                                 spec["pool"], spec["act"]],
                                [x[r], spec["W"], spec["b"], spec["bn_scale"], spec["bn_shift"], out[r], scratch,
                                 state])
                program.states += [] if state is None else [state]
                stores *= spec["pool"]
            elif kind == "lstm":
                scratch = _zeros((spec["T"] + 1) * 4 * spec["Up"] + 2 * spec["Up"])
                state = _state(stores, spec["T"] * spec["C_in"], spec["T"] * 4 * spec["Up"])
                dense = body[k + 1][1] if k + 1 < len(body) and body[k + 1][0] == "dense" else None
                if fuse and dense is not None and dense["format"] != _FORMAT_CODES["int8"]:
                    fed.add(k + 1)
                    out = dense_output(k + 1, dense)
                    for r in rows:
                        program.add([_OP_LSTM_DENSE, spec["T"], spec["C_in"], spec["U"], spec["Up"], out.shape[1],
                                     dense["act"], dense["format"]],
                                    [x[r], spec["W"], spec["b"], scratch, state, dense["W"], dense["b"], out[r]])
                else:
                    out = _zeros((batch, spec["T"] * spec["U"]))
                    for r in rows:
                        program.add([_OP_LSTM, spec["T"], spec["C_in"], spec["U"], spec["Up"]],
                                    [x[r], spec["W"], spec["b"], out[r], scratch, state])
                program.states += [] if state is None else [state]
                stores = 0   # its output, a whole new sequence each call, is never a moved-on one
            else:
                stores = 0
                out = dense_output(k, spec)
                self._add_dense(program, spec, x, out)
            x = out
        if window is not None:
            base = None
            if window["linear"] is not None:
                base = _zeros((batch, _padded(window["horizon"])))
                self._add_dense(program, window["linear"], z, base)
            for r in rows:
                b = None if base is None else base[r]
                if window["parts"]:   # the head's input h is the body's last buffer
                    program.add([_OP_COMBINE, window["horizon"], 1, layers["features"]], [ms[r], b, x[r],
                                                                                          self._output[r]])
                else:
                    program.add([_OP_COMBINE, window["horizon"], 0, 0], [ms[r], b, x[r], self._output[r]])

    @staticmethod
    def _add_dense(program: _Program, spec: dict, x: np.ndarray, out: np.ndarray) -> None:
        int8 = spec["format"] == _FORMAT_CODES["int8"]
        # the input quantised per row, then its magnitudes
        quantised = _zeros(2 * _quad_padded(spec["n_in"]), np.int8) if int8 else None
        program.add([_OP_DENSE, spec["n_in"], spec["n_out"], out.shape[1], spec["act"], spec["format"], x.shape[0],
                     x.shape[1]], [x, spec["W"], spec["b"], spec["scale"], out, quantised])

    def reused(self) -> list[int]:
        """How many calls reused each keeping op's rows so far (Conv blocks, then the first
        LSTM layer; empty without ``reuse``)."""
        return [int(state[:_HEADER_FLOATS].view(np.int32)[_REUSED]) for state in self._states]

    def run(self) -> np.ndarray:
        status = self._run()
        if status:
            raise RuntimeError(f"network kernel: op {status - 1} has an unknown code")
        return self._view


def _state(stores: int, n_in: int, n_rows: int) -> np.ndarray | None:
    """The state of an op that keeps its rows for ``stores`` phases of its input (None for
    none, or more than the kernel's ``MAX_STORES``): ``network_kernel.c``'s ``StoreHeader``
    (``stores`` first), then per store the input (``n_in`` floats) and its rows (``n_rows``)."""
    if not 0 < stores <= _MAX_STORES:
        return None
    state = _zeros(_HEADER_FLOATS + stores * (n_in + n_rows))
    state[:1].view(np.int32)[0] = stores
    return state


def _dense(layer, act: int, weights: str, large_format: bool = True) -> dict:
    """A ``nn.Linear`` as a Dense op: ``weights`` if it has ``INT8_MIN_WEIGHTS`` or more and
    ``large_format``, else float32."""
    weight = _float(layer.weight)
    chosen = weights if large_format and weight.size >= INT8_MIN_WEIGHTS else "float32"
    packed, scale, _ = quantised_weights(weight, chosen)
    n_out, n_in = weight.shape
    bias = _float(layer.bias) if layer.bias is not None else np.zeros(n_out)
    return {"n_in": n_in, "n_out": n_out, "act": act, "format": _FORMAT_CODES[chosen], "W": packed,
            "b": _vector(bias, n_out), "scale": None if scale is None else _vector(scale, n_out, 1.0)}


def _dense_chain(module, act: int, weights: str) -> list[tuple[str, dict]]:
    """A ``nn.Linear``, or the ``nn.Sequential`` of Linear layers that ``low_rank_copy``
    makes of one (the activation after the last)."""
    from torch import nn

    if isinstance(module, nn.Linear):
        return [("dense", _dense(module, act, weights))]
    if isinstance(module, nn.Sequential) and all(isinstance(m, nn.Linear) for m in module):
        return [("dense", _dense(m, act if k == len(module) - 1 else 0, weights)) for k, m in enumerate(module)]
    raise CompiledUnsupported(f"the compiled engine runs Linear layers here, got {type(module).__name__}")


def _conv_blocks(stack, samples: int, channels: int) -> tuple[list, int, int]:
    from torch import nn

    ops, modules = [], [m for m in stack.layers if not isinstance(m, nn.Dropout)]
    if len(modules) % 4:
        raise CompiledUnsupported("Conv blocks must be Conv1d, activation, BatchNorm1d, MaxPool1d")
    for k in range(0, len(modules), 4):
        conv, act, bn, pool = modules[k:k + 4]
        size = pool.kernel_size if isinstance(pool.kernel_size, int) else pool.kernel_size[0]
        stride = pool.stride if isinstance(pool.stride, int) else pool.stride[0]
        if (not isinstance(conv, nn.Conv1d) or not isinstance(bn, nn.BatchNorm1d) or not isinstance(pool, nn.MaxPool1d)
                or conv.padding != (0,) or conv.stride != (1,) or conv.dilation != (1,) or conv.groups != 1
                or stride != size or pool.padding != 0 or pool.dilation != 1 or pool.ceil_mode):
            raise CompiledUnsupported("Conv blocks must be Conv1d (valid, stride 1), activation, BatchNorm1d, "
                                      "MaxPool1d (stride = window)")
        w = _float(conv.weight)                       # (C_out, C_in, K)
        c_out, c_in, kernel = w.shape
        scale = _float(bn.weight) / np.sqrt(_float(bn.running_var) + bn.eps)
        shift = _float(bn.bias) - _float(bn.running_mean) * scale
        ops.append(("conv", {"T_in": samples, "T_out": (samples - kernel + 1) // size, "C_in": c_in, "C_out": c_out, "C_pad": _padded(c_out), "K": kernel,
                             "pool": size, "act": _activation_code(act),
                             "W": pack_columns(w.transpose(2, 1, 0).reshape(kernel * c_in, c_out), np.float32),
                             "b": _vector(_float(conv.bias), c_out), "bn_scale": _vector(scale, c_out, 1.0),
                             "bn_shift": _vector(shift, c_out)}))
        samples, channels = (samples - kernel + 1) // size, c_out
    return ops, samples, channels


def _lstm_layers(lstm, samples: int, channels: int) -> tuple[list, int]:
    if not lstm.batch_first or lstm.bidirectional or getattr(lstm, "proj_size", 0):
        raise CompiledUnsupported("LSTM layers must be batch-first, one direction, no projection")
    ops, units = [], lstm.hidden_size
    up = _padded(units)
    for layer in range(lstm.num_layers):
        w_ih, w_hh = _float(getattr(lstm, f"weight_ih_l{layer}")), _float(getattr(lstm, f"weight_hh_l{layer}"))
        bias = _float(getattr(lstm, f"bias_ih_l{layer}")) + _float(getattr(lstm, f"bias_hh_l{layer}"))
        packed_t = np.zeros((channels + up, 4 * up))   # rows [x_t; h], columns gates i, f, g, o each padded
        b = _zeros(4 * up)
        for gate in range(4):
            rows = slice(gate * units, (gate + 1) * units)
            columns = slice(gate * up, gate * up + units)
            packed_t[:channels, columns] = w_ih[rows].T
            packed_t[channels:channels + units, columns] = w_hh[rows].T
            b[columns] = bias[rows]
        packed = _aligned(np.concatenate([pack_columns(packed_t[:channels], np.float32),
                                          pack_columns(packed_t[channels:], np.float32)]))
        ops.append(("lstm", {"T": samples, "C_in": channels, "U": units, "Up": up, "W": packed, "b": b}))
        channels = units
    return ops, channels


def _layers(model, input_samples: int, n_inputs: int, weights: str) -> dict:
    """The model as the kernel's layer list (see ``CompiledRunner``)."""
    from tremor_networks.architectures import ForecastNet, ScaledParts, WindowScaledForecaster

    parts = isinstance(model, ScaledParts)
    if parts:
        model = model.model
    window = None
    body = model
    if isinstance(model, WindowScaledForecaster):
        if n_inputs != 1:
            raise CompiledUnsupported("the window scaling scales one channel")
        body = model.body
        horizon = body.out.out_features
        linear = None if model.linear is None else _dense(model.linear, 0, weights, large_format=False)
        window = {"linear": linear, "horizon": horizon, "parts": parts}
    elif parts:
        raise CompiledUnsupported("ScaledParts wraps a window-scaled network")
    if not isinstance(body, ForecastNet):
        raise CompiledUnsupported(f"the compiled engine runs Conv / LSTM / Dense networks in sequence "
                                  f"(ForecastNet); got {type(body).__name__} (the Y networks are not supported)")
    ops, samples, channels = [], input_samples, n_inputs
    if body.conv is not None:
        conv, samples, channels = _conv_blocks(body.conv, samples, channels)
        ops += conv
    if body.lstm is not None:
        lstm, channels = _lstm_layers(body.lstm.lstm, samples, channels)
        ops += lstm
    act = _activation_code(body.act)
    for layer in body.hidden:
        ops += _dense_chain(layer, act, weights)
    if parts:
        features = ops[-1][1]["n_out"] if ops[-1][0] == "dense" else samples * channels
        return {"window": window, "body": ops, "features": features, "outputs": 2 + window["horizon"] + features}
    ops += _dense_chain(body.out, _activation_code(body.out_act), weights)
    outputs = ops[-1][1]["n_out"]
    return {"window": window, "body": ops, "features": 0, "outputs": outputs}

