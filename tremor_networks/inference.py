"""Fast batch-1 inference of a trained network on the CPU, one thread, by three engines
(``ENGINES``), all measured by ``benchmarks/nn_inference.py`` against plain eager torch:

* ``onnxruntime``: the network is exported
  to ONNX in memory at start-up (torch's TorchScript-based exporter, ``dynamo=False``: it
  needs no onnxscript; export + session take 0.03 s for the in-loop model, plus about 1 s
  for the first import of ``torch.onnx`` in a process, so nothing is cached) and run by an ONNX
  Runtime ``InferenceSession`` with one intra-op and one inter-op thread, sequential
  execution and every graph optimisation (``ORT_ENABLE_ALL``: Conv + tanh and Gemm + tanh
  fused; the BatchNorm follows the tanh, Keras's order, so it cannot be folded into the
  Conv). Inputs and outputs are bound once to fixed buffers (IOBinding), so a call copies
  nothing.
* ``torchscript``: the network traced and frozen by TorchScript, run under
  ``torch.inference_mode``.
* ``compiled`` (``DEFAULT_ENGINE``, the in-loop forecaster's default: the fastest in that
  benchmark, equal to torch within ``compiled.FLOAT32_TOLERANCE``): the whole network in one
  call of a C kernel built for this processor at first use (``tremor_networks.compiled``:
  Conv / LSTM / Dense networks in sequence); without a C compiler, and for the Y networks
  it does not run, ``batch_runner`` warns and runs ONNX Runtime instead.

Where the time goes (ONNX Runtime's profile of Seq CNN-LSTM 1 at 1 kHz, one thread): the
final Dense (15936 x 100 weights, 6.4 MB read per call) about 260 us, the LSTM over 498
steps about 210 us, the Conv block about 80 us; the Dense is memory-bound, so float32
batch-1 inference stays near 550 us whatever the engine.

Weights (``WEIGHT_FORMATS``): ``float32`` (exact, the default), or for the weights of the large
Dense layers (``INT8_MIN_WEIGHTS`` or more; the LSTM, the Conv and small Dense layers stay
float32) ``int8`` or ``float16``. ``int8`` with ONNX Runtime: quantised after export by its
dynamic quantisation (one scale per output channel, the activations quantised per call);
with ``compiled``: one scale per output unit, the layer's input quantised per call to
int8 (``compiled.input_levels``), the sums exact in int32 (the LSTM stays float32). ``float16``
(``compiled`` only): half precision converted on the fly. A half or a quarter of the bytes
to read for the memory-bound Dense layers, at an accuracy cost that
``benchmarks/nn_inference.py`` reports.

``rank32``, ``rank16``, ``rank8`` (any engine): each large Dense layer (``INT8_MIN_WEIGHTS``
or more weights) replaced by its truncated singular-value decomposition, two Dense layers
through that many units (``low_rank_copy``): 15936 x 100 weights become 15936 x r + r x 100,
read per call, at the accuracy cost of the singular values left out (a trained layer's
spectrum falls fast; ``benchmarks/nn_inference.py`` reports the cost on a trained network).

Both serve exactly the ``(batch, input_samples, n_inputs)`` they were made for and compute
the eager model's function (the tests check 1e-5). A runner's ``input`` is the float32
buffer to fill; ``run()`` returns the ``(batch, horizon)`` float32 forecast (a buffer
reused by the next call).
"""
from __future__ import annotations

import io
import warnings
from contextlib import contextmanager

import numpy as np

from tremor_networks.compiled import INT8_MIN_WEIGHTS

ENGINES = ("onnxruntime", "torchscript", "compiled")
DEFAULT_ENGINE = "compiled"   # the in-loop forecaster's (NetworkForecast, the predictor's nn_engine)
WEIGHT_FORMATS = ("float32", "float16", "int8", "rank32", "rank16", "rank8")
ONNX_OPSET = 17
GRAPH_OPTIMISATIONS = ("disable", "basic", "extended", "all")


def set_one_thread() -> None:
    """One intra-op torch thread: batch-1 forecasts are too small to share, and threads
    fight the co-simulation's other FMUs for the cores (process-wide torch setting)."""
    import torch

    torch.set_num_threads(1)


@contextmanager
def _tracing():
    """No autograd, and quiet about what tracing a fixed-shape network always reports."""
    import torch

    with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
        # TorchScript is deprecated in favour of torch.compile / torch.export, which need a
        # C++ compiler or onnxscript and take far longer at every start of an FMU; TorchScript
        # still works in this (pinned) torch and is what the benchmark measures
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.(jit|onnx)")
        warnings.filterwarnings("ignore", message=r".*legacy TorchScript-based ONNX export")
        # nn.LSTM's input-shape checks become constants of the trace: right, as the trace
        # serves exactly the (batch, input_samples, n_inputs) it was made for
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", message=r".*batch_size other than 1.*LSTM")
        yield


def frozen_model(model, input_samples: int, n_inputs: int, batch: int = 1):
    """``model`` traced for ``(batch, input_samples, n_inputs)`` inputs and frozen; the
    result is callable like the model (float32 tensors in, ``(batch, horizon)`` out)."""
    import torch

    with _tracing():
        return torch.jit.freeze(torch.jit.trace(model.eval(), torch.zeros(batch, input_samples, n_inputs)))


def onnx_bytes(model, input_samples: int, n_inputs: int, batch: int = 1) -> bytes:
    """``model`` exported to an ONNX graph for ``(batch, input_samples, n_inputs)`` inputs
    (input ``x``, output ``y``)."""
    import torch

    buffer = io.BytesIO()
    with _tracing():
        torch.onnx.export(model.eval(), (torch.zeros(batch, input_samples, n_inputs),), buffer, dynamo=False,
                          opset_version=ONNX_OPSET, input_names=["x"], output_names=["y"])
    return buffer.getvalue()


class TorchScriptRunner:
    """The frozen TorchScript graph; ``input`` shares memory with the traced input tensor."""

    def __init__(self, model, input_samples: int, n_inputs: int, batch: int = 1):
        import torch

        set_one_thread()
        self._model = frozen_model(model, input_samples, n_inputs, batch)
        self._x = torch.zeros(batch, input_samples, n_inputs)
        self.input = self._x.numpy()
        self._inference_mode = torch.inference_mode

    def run(self) -> np.ndarray:
        with self._inference_mode():
            return self._model(self._x).numpy()


class OnnxRuntimeRunner:
    """An ONNX Runtime session on one thread with the input and output bound to buffers."""

    def __init__(self, model, input_samples: int, n_inputs: int, batch: int = 1, optimisation: str = "all",
                 weights: str = "float32"):
        import onnxruntime as ort

        if optimisation not in GRAPH_OPTIMISATIONS:
            raise ValueError(f"optimisation must be one of {', '.join(GRAPH_OPTIMISATIONS)}, got {optimisation!r}")
        problems = weight_problems("onnxruntime", weights)
        if problems:
            raise ValueError("; ".join(problems))
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        level = "ORT_DISABLE_ALL" if optimisation == "disable" else f"ORT_ENABLE_{optimisation.upper()}"
        options.graph_optimization_level = getattr(ort.GraphOptimizationLevel, level)
        graph = onnx_bytes(model, input_samples, n_inputs, batch)
        if weights == "int8":
            graph = int8_dense_weights(graph)
        self.session = ort.InferenceSession(graph, options, providers=["CPUExecutionProvider"])
        horizon = self.session.get_outputs()[0].shape[1]
        self.input = np.zeros((batch, input_samples, n_inputs), np.float32)
        self._output = np.zeros((batch, horizon), np.float32)
        self._binding = self.session.io_binding()
        self._binding.bind_ortvalue_input("x", ort.OrtValue.ortvalue_from_numpy(self.input))
        self._binding.bind_ortvalue_output("y", ort.OrtValue.ortvalue_from_numpy(self._output))
        self._run = self.session.run_with_iobinding

    def run(self) -> np.ndarray:
        self._run(self._binding)
        return self._output


def int8_dense_weights(graph: bytes, min_weights: int = INT8_MIN_WEIGHTS) -> bytes:
    """``graph`` with the weights of its large MatMul and Gemm nodes (``min_weights`` or
    more) quantised to int8 per output channel (ONNX Runtime's dynamic quantisation, which
    reads and writes files). The small layers (a residual's linear predictor, a forecast
    head) carry most of the forecast and cost little: they stay float32."""
    import logging
    import tempfile
    from pathlib import Path

    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    model = onnx.load_from_string(graph)
    sizes = {t.name: int(np.prod(t.dims)) for t in model.graph.initializer}
    large = [n.name for n in model.graph.node if n.op_type in ("MatMul", "Gemm")
             and max((sizes.get(i, 0) for i in n.input), default=0) >= min_weights]
    if not large:
        return graph
    with tempfile.TemporaryDirectory() as folder:
        source, target = Path(folder) / "float32.onnx", Path(folder) / "int8.onnx"
        source.write_bytes(graph)
        quiet = logging.getLogger().level
        logging.getLogger().setLevel(logging.ERROR)   # its advice to pre-process: not needed for Dense weights
        try:
            # it rewrites a Gemm as a MatMul named <name>_MatMul before quantising: both names
            quantize_dynamic(source, target, op_types_to_quantize=["MatMul", "Gemm"],
                             nodes_to_quantize=large + [f"{name}_MatMul" for name in large],
                             weight_type=QuantType.QInt8, per_channel=True)
        finally:
            logging.getLogger().setLevel(quiet)
        return target.read_bytes()


def low_rank_copy(model, rank: int, min_weights: int = INT8_MIN_WEIGHTS):
    """A copy of ``model`` (evaluation mode) in which every ``nn.Linear`` with ``min_weights``
    or more weights and more than ``rank`` rows and columns is the product of its best rank-
    ``rank`` approximation (truncated SVD, the singular values split evenly between the two
    factors): ``Linear(n_in, rank, bias=False)`` then ``Linear(rank, n_out)`` with its bias."""
    import copy

    import torch
    from torch import nn

    model = copy.deepcopy(model).eval()
    wide = [(parent, name, child) for parent in model.modules() for name, child in parent.named_children()
            if isinstance(child, nn.Linear) and child.weight.numel() >= min_weights
            and min(child.weight.shape) > rank]
    for parent, name, layer in wide:
        with torch.no_grad():
            u, sigma, vh = torch.linalg.svd(layer.weight.double(), full_matrices=False)
            root = sigma[:rank].sqrt()
            first = nn.Linear(layer.in_features, rank, bias=False)
            second = nn.Linear(rank, layer.out_features, bias=layer.bias is not None)
            first.weight.copy_((root[:, None] * vh[:rank]).float())
            second.weight.copy_((u[:, :rank] * root[None, :]).float())
            if layer.bias is not None:
                second.bias.copy_(layer.bias)
        setattr(parent, name, nn.Sequential(first, second))
    return model


def batch_runner(model, input_samples: int, n_inputs: int, batch: int = 1, engine: str = "onnxruntime",
                 weights: str = "float32"):
    """A runner of ``model`` by ``engine`` (``ENGINES``) with ``weights`` (``WEIGHT_FORMATS``;
    ``int8`` needs ``onnxruntime`` or ``compiled``, ``float16`` needs ``compiled``; ``rank<r>``
    runs ``low_rank_copy(model, r)``). ``compiled`` without a working C compiler, or for a
    network it does not run (the Y networks): a ``RuntimeWarning`` and ONNX Runtime (float32
    for ``float16``)."""
    problems = weight_problems(engine, weights)
    if problems:
        raise ValueError("; ".join(problems))
    if weights.startswith("rank"):
        model, weights = low_rank_copy(model, int(weights[4:])), "float32"
    if engine == "torchscript":
        return TorchScriptRunner(model, input_samples, n_inputs, batch)
    if engine == "compiled":
        from tremor_networks.compiled import CompiledRunner, CompiledUnsupported, KernelBuildError

        try:
            return CompiledRunner(model, input_samples, n_inputs, batch, weights=weights)
        except (KernelBuildError, CompiledUnsupported) as exc:
            weights = "float32" if weights == "float16" else weights
            warnings.warn(f"the network runs on ONNX Runtime ({weights}) instead of the compiled engine: {exc}",
                          RuntimeWarning, stacklevel=2)
    return OnnxRuntimeRunner(model, input_samples, n_inputs, batch, weights=weights)


def weight_problems(engine: str, weights: str) -> list[str]:
    """What is wrong with ``engine`` and ``weights`` together (empty: nothing)."""
    if engine not in ENGINES:
        return [f"engine must be one of {', '.join(map(repr, ENGINES))}, got {engine!r}"]
    if weights not in WEIGHT_FORMATS:
        return [f"weights must be one of {', '.join(map(repr, WEIGHT_FORMATS))}, got {weights!r}"]
    if engine == "torchscript" and not (weights == "float32" or weights.startswith("rank")):
        return [f"weights {weights!r} need engine 'onnxruntime' or 'compiled' (torchscript runs float32)"]
    if engine == "onnxruntime" and weights == "float16":
        return ["weights 'float16' need engine 'compiled'"]
    return []
