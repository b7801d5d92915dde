"""The torch view of a window split (imports torch; ``TremorDataset.torch_dataset`` loads
this module only when asked, so the rest of the package stays torch-free)."""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset


class WindowTensorDataset(Dataset):
    """``(input, target)`` pairs, float32 tensors of shapes ``(input_samples, n_inputs)`` and
    ``(output_samples, n_targets)``; windows are copied out of the shared arrays one at a
    time, as a ``DataLoader`` asks for them."""

    def __init__(self, split):
        self.split = split

    def __len__(self) -> int:
        return len(self.split)

    def __getitem__(self, index: int):
        if not -len(self) <= index < len(self):
            raise IndexError(f"window {index} out of range for {len(self)} {self.split.name} windows")
        # a copy: the window is a read-only view into arrays shared by all windows
        return (torch.from_numpy(np.array(self.split.inputs[index])),
                torch.from_numpy(np.array(self.split.targets[index])))
