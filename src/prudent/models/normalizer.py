"""Feature normalisers whose statistics are buffers, so they are saved and restored with the model."""

from __future__ import annotations

import torch
from torch import nn


class Normalizer(nn.Module):
    """x -> (x - mean) / std per feature; std floored at `eps`. Fit from data with `fit`.

    A constant feature (std 0, such as the Point's magnetometer z on the Goal tasks) keeps the
    floor. A dynamics model's input and delta-target normalisers then share it, so the normalised
    input of a predicted state is the accumulated normalised prediction, as with the std of 1
    that PETS and MBPO give such a feature.
    """

    def __init__(self, size: int, eps: float = 1e-6) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(size))
        self.register_buffer("std", torch.ones(size))
        self.eps = eps

    def fit(self, data: torch.Tensor) -> None:
        """Set the statistics from (N, size) data."""
        if data.ndim != 2 or data.shape[1] != self.mean.numel():
            raise ValueError(f"expected (N, {self.mean.numel()}) data, got {tuple(data.shape)}")
        if not torch.isfinite(data).all():
            raise ValueError("normaliser data contains NaN or inf")
        self.mean.copy_(data.mean(0))
        self.std.copy_(data.std(0, unbiased=False).clamp_min(self.eps) if len(data) > 1 else torch.ones_like(self.std))

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean

    def denormalize_scale(self, s: torch.Tensor) -> torch.Tensor:
        """A standard deviation in normalised units back to data units."""
        return s * self.std
