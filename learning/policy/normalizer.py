"""Min-max normalisation to [-1, 1] per dimension (diffusion_policy's 'limits' mode), saved with the weights.

A dimension that never varies in the data (the expert never turns the wrist: the rotation deltas are all 0)
has no range; it maps to 0, and back to its constant from any value, instead of dividing by zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

RANGE_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class MinMaxNormalizer:
    low: np.ndarray  # (D,)
    high: np.ndarray  # (D,)

    @classmethod
    def fit(cls, data: np.ndarray) -> MinMaxNormalizer:
        """From rows (..., D): the per-dimension minimum and maximum."""
        flat = np.asarray(data, dtype=np.float64).reshape(-1, np.shape(data)[-1])
        return cls(flat.min(axis=0), flat.max(axis=0))

    def _scale_offset(self) -> tuple[np.ndarray, np.ndarray]:
        span = self.high - self.low
        flat = span < RANGE_EPS
        scale = np.where(flat, 1.0, 2.0 / np.where(flat, 1.0, span))
        offset = np.where(flat, -self.low, -1.0 - self.low * scale)  # a constant dimension maps to 0
        return scale, offset

    def normalize(self, x: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        scale, offset = self._scale_offset()
        if isinstance(x, torch.Tensor):
            return x * torch.as_tensor(scale, dtype=x.dtype, device=x.device) + torch.as_tensor(
                offset, dtype=x.dtype, device=x.device
            )
        return np.asarray(x) * scale + offset

    def unnormalize(self, y: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
        """Back to the data's units; a constant dimension returns its constant whatever y holds there (a sampled
        chunk is never exactly 0 there: read as y + low, a wrist the expert never turned would turn y radians)."""
        scale, offset = self._scale_offset()
        flat = self.high - self.low < RANGE_EPS
        if isinstance(y, torch.Tensor):
            x = (y - torch.as_tensor(offset, dtype=y.dtype, device=y.device)) / torch.as_tensor(
                scale, dtype=y.dtype, device=y.device
            )
            return torch.where(
                torch.as_tensor(flat, device=y.device), torch.as_tensor(self.low, dtype=y.dtype, device=y.device), x
            )
        return np.where(flat, self.low, (np.asarray(y) - offset) / scale)

    def to_dict(self) -> dict[str, Any]:
        return {"low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MinMaxNormalizer:
        return cls(np.asarray(d["low"], dtype=np.float64), np.asarray(d["high"], dtype=np.float64))
