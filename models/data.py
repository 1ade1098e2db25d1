"""Torch access to dataset files made by ``python -m generator dataset``."""

from __future__ import annotations

import os

import numpy as np
import torch
from torch.utils.data import Dataset as TorchDataset

from generator.dataset import Dataset, load


class TyreFaultDataset(TorchDataset):
    """Samples of a dataset file as tensors.

    Each item is ``(x, label, deflation_pct)``: the feature vector (float32, NaN
    where a mode was not found) or, with ``inputs="raw"``, the raw window (window,
    4), the class index (int64: 0 none, 1 fl, 2 fr, 3 rl, 4 rr) and the faulty
    tyre's pressure loss (float32, %).

    Parameters
    ----------
    source : path or Dataset
        A dataset file, or one already loaded with :func:`generator.dataset.load`.
    inputs : {"features", "raw"}
        Which stored input to serve.
    """

    def __init__(self, source: str | os.PathLike[str] | Dataset, inputs: str = "features") -> None:
        self.dataset = source if isinstance(source, Dataset) else load(source)
        if inputs == "features":
            x = self.dataset.features
        elif inputs == "raw":
            if "raw" not in self.dataset.arrays:
                from generator.dataset import DatasetError

                raise DatasetError(f"{self.dataset.path}: holds no raw windows (--store features)")
            x = self.dataset.arrays["raw"]
        else:
            raise ValueError(f"inputs must be 'features' or 'raw', got {inputs!r}")
        self.x = torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))
        self.label = torch.from_numpy(self.dataset.arrays["label"].astype(np.int64))
        self.deflation = torch.from_numpy(self.dataset.arrays["deflation_pct"].astype(np.float32))

    def __len__(self) -> int:
        return int(self.label.shape[0])

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.x[index], self.label[index], self.deflation[index]
