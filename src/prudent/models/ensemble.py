"""A batched ensemble of MLPs: every member evaluated by one batched matmul per layer.

Letters: E members, N rows per member, I input width, D output width.

Weights are (E, in, out) tensors and a layer is one `torch.baddbmm` over the stacked members, so
no Python loop ever runs over members or particles. `forward` takes (E, N, I) inputs. For fast
planning, `cast_weights(dtype)` returns a frozen copy of the weights in bfloat16 that `forward`
uses through `weights=`: hidden activations are bfloat16, the output is returned in float32.

At inference (no autograd graph) the rows go through the layers in blocks whose widest activation
is at most `INFERENCE_BLOCK_BYTES`, so that a block's activations stay in the processor's cache
between layers instead of streaming through memory: the CAP paper's planner (5 members x 2000
rows x width 200) measured 1.32x faster with 1 and 2 threads, width 1024 unchanged (0.96-1.05x),
float32 on AVX2 (docs/results/planner-bench.md).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import torch
from torch import nn

INFERENCE_BLOCK_BYTES = 4 * 2**20
ACTIVATIONS = {"silu": nn.functional.silu, "relu": nn.functional.relu, "tanh": torch.tanh}


class EnsembleLinear(nn.Module):
    """E independent linear layers (in -> out) applied to (E, N, in) inputs."""

    def __init__(self, members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(members, in_features, out_features))
        self.bias = nn.Parameter(torch.zeros(members, 1, out_features))
        bound = 1.0 / in_features**0.5  # truncated-normal init as in PETS, scale 1/sqrt(fan_in)
        nn.init.trunc_normal_(self.weight, std=bound, a=-2 * bound, b=2 * bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class EnsembleMLP(nn.Module):
    """E MLPs I -> hidden... -> D with a shared activation, evaluated together."""

    def __init__(
        self, members: int, in_features: int, out_features: int, hidden: Sequence[int], activation: str = "silu"
    ) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation '{activation}'; valid choices: {', '.join(ACTIVATIONS)}")
        sizes = [in_features, *hidden, out_features]
        self.layers = nn.ModuleList(EnsembleLinear(members, a, b) for a, b in itertools.pairwise(sizes))
        self.activation = ACTIVATIONS[activation]
        self.activation_name = activation
        self.members = members

    def forward(self, x: torch.Tensor, weights: list[tuple[torch.Tensor, torch.Tensor]] | None = None) -> torch.Tensor:
        """(E, N, I) -> (E, N, D) float32. `weights`: a `cast_weights` copy to compute in its dtype."""
        if weights is None:
            weights = [(layer.weight, layer.bias) for layer in self.layers]
        if torch.is_grad_enabled():
            return self._layers(x, weights, inplace=False)
        members, rows = x.shape[0], x.shape[1]
        widest = max(w.shape[-1] for w, _ in weights)
        block = max(1, INFERENCE_BLOCK_BYTES // (members * widest * weights[0][0].element_size()))
        if rows <= block:
            return self._layers(x, weights, inplace=True)
        out = torch.empty(members, rows, weights[-1][0].shape[-1], dtype=torch.float32, device=x.device)
        for start in range(0, rows, block):  # a few cache-sized blocks, not a loop over rows
            out[:, start : start + block] = self._layers(x[:, start : start + block], weights, inplace=True)
        return out

    def _layers(self, x: torch.Tensor, weights: list[tuple[torch.Tensor, torch.Tensor]], inplace: bool) -> torch.Tensor:
        h = x.to(weights[0][0].dtype)
        last = len(weights) - 1
        for i, (w, b) in enumerate(weights):
            h = torch.baddbmm(b, h, w)
            if i < last:
                h = self._activate(h, inplace)  # in place when no graph is recorded
        return h.float()

    def _activate(self, h: torch.Tensor, inplace: bool) -> torch.Tensor:
        if not inplace:
            return self.activation(h)
        if self.activation_name == "tanh":
            return h.tanh_()
        return self.activation(h, inplace=True)

    def cast_weights(self, dtype: torch.dtype) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """A detached copy of every layer's (weight, bias) in `dtype`, for inference."""
        return [(layer.weight.detach().to(dtype), layer.bias.detach().to(dtype)) for layer in self.layers]

    def nonfinite_members(self) -> list[int]:
        """Indices of the members with a NaN or inf in any weight or bias."""
        bad = torch.zeros(self.members, dtype=torch.bool, device=self.layers[0].weight.device)
        for layer in self.layers:
            bad |= ~torch.isfinite(layer.weight).flatten(1).all(1) | ~torch.isfinite(layer.bias).flatten(1).all(1)
        return torch.nonzero(bad).flatten().tolist()

    def weight_norms(self) -> torch.Tensor:
        """Sum of squared weights per member (E,), for weight decay."""
        return sum((layer.weight**2).sum((1, 2)) for layer in self.layers)
