"""Batched uncertainty measures over an ensemble's predictions.

Letters: E members, N rows, D predicted dimensions. Every function reduces over members (and
dimensions) in one tensor op and returns one value per row, shape (N,).
"""

from __future__ import annotations

import torch


def max_std_norm(std: torch.Tensor) -> torch.Tensor:
    """CAP's penalty u(s, a): max over members of the L2 (Frobenius) norm of the predicted std. (E, N, D) -> (N,)."""
    return torch.linalg.vector_norm(std, dim=-1).amax(0)


def disagreement(mean: torch.Tensor) -> torch.Tensor:
    """Ensemble disagreement: L2 norm over dimensions of the std of the members' means. (E, N, D) -> (N,)."""
    return torch.linalg.vector_norm(mean.std(0, unbiased=False), dim=-1)


def mean_pairwise_kl(mean: torch.Tensor, var: torch.Tensor) -> torch.Tensor:
    """CMBPO Eq. (11): 1/(M(M-1)) sum_{m != n} KL(N_m || N_n) of diagonal Gaussians. (E, N, D) x2 -> (N,)."""
    M = mean.shape[0]
    if M < 2:
        raise ValueError("the pairwise KL needs at least two members")
    m_i, m_j = mean.unsqueeze(1), mean.unsqueeze(0)  # (M, 1, N, D), (1, M, N, D)
    v_i, v_j = var.unsqueeze(1), var.unsqueeze(0)
    kl = 0.5 * (torch.log(v_j / v_i) + (v_i + (m_i - m_j) ** 2) / v_j - 1.0).sum(-1)  # (M, M, N)
    return kl.sum((0, 1)) / (M * (M - 1))
