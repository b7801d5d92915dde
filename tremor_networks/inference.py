"""Fast batch-1 inference of a trained network on the CPU with torch (ONNX Runtime is not
installed here): evaluation mode, ``torch.inference_mode``, one intra-op thread, and the
network traced and frozen by TorchScript, which removes Python dispatch between layers
(measured by ``benchmarks/nn_inference.py`` against plain eager torch). The frozen graph
computes the same operations, so its forecasts equal the eager model's.
"""
from __future__ import annotations

import warnings

import torch


def set_one_thread() -> None:
    """One intra-op thread: batch-1 forecasts are too small to share, and threads fight the
    co-simulation's other FMUs for the cores (process-wide torch setting)."""
    torch.set_num_threads(1)


def frozen_model(model: torch.nn.Module, input_samples: int, n_inputs: int, batch: int = 1):
    """``model`` traced for ``(batch, input_samples, n_inputs)`` inputs and frozen; the
    result is callable like the model (float32 tensors in, ``(batch, horizon)`` out)."""
    model = model.eval()
    example = torch.zeros(batch, input_samples, n_inputs)
    with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
        # TorchScript is deprecated in favour of torch.compile, which needs a C++ compiler
        # and seconds to minutes of compiling at every start of an FMU; TorchScript still
        # works in this torch and is what the benchmark measures
        warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"torch\.jit")
        # nn.LSTM's input-shape checks become constants of the trace: right, as the trace
        # serves exactly the (batch, input_samples, n_inputs) it was made for
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        return torch.jit.freeze(torch.jit.trace(model, example))
