"""Count-based cost penalties u(s, a) of the CAP paper (Sections 4.1 and 4.2).

All take the visit counts n(s, a) (any shape) and return an array of the same shape.

- `count_penalty`: the practical u = kappa / sqrt(n) (Section 4.2). kappa absorbs the gamma * beta
  factor of Eq. (5), so the conservative cost is simply c + u. Unvisited pairs count as n = 1.
- `theorem_penalty`: Theorem 4.3, u = sqrt(|S| / (8 n) ln(4 |S| |A| / delta)).
- `corollary_penalty`: Corollary 4.4, the same with ln(4 K |S| |A| / delta) for K iterations.

The theorem and corollary bound the IPM d_F(T-hat(s,a), T(s,a)) for F = {f : ||f||_inf <= 1}, which
never exceeds 2 (twice the total variation); both are clipped at 2, and at n = 0 they are 2. In
Eq. (5) they enter as gamma * beta * u, with beta = c_max / (1 - gamma) bounding V_c (Assumption
4.1); `bound_cost_term` computes that product.
"""

from __future__ import annotations

import numpy as np

MAX_IPM = 2.0  # sup over ||f||_inf <= 1 of |E_p f - E_q f| is ||p - q||_1 <= 2


def count_penalty(visits: np.ndarray, kappa: float) -> np.ndarray:
    """u(s, a) = kappa / sqrt(max(n(s, a), 1))."""
    if kappa < 0:
        raise ValueError(f"kappa must be non-negative, got {kappa}")
    return kappa / np.sqrt(np.maximum(visits, 1.0))


def _concentration(visits: np.ndarray, n_states: int, log_term: float) -> np.ndarray:
    n = np.asarray(visits, dtype=np.float64)
    with np.errstate(divide="ignore"):
        u = np.sqrt(n_states / (8.0 * n) * log_term)
    return np.minimum(np.where(n > 0, u, MAX_IPM), MAX_IPM)


def theorem_penalty(visits: np.ndarray, n_states: int, n_actions: int, delta: float) -> np.ndarray:
    """Theorem 4.3: sqrt(|S| / (8 n) ln(4 |S| |A| / delta)), clipped at 2."""
    if not 0.0 < delta <= 1.0:
        raise ValueError(f"delta must lie in (0, 1], got {delta}")
    return _concentration(visits, n_states, np.log(4.0 * n_states * n_actions / delta))


def corollary_penalty(visits: np.ndarray, n_states: int, n_actions: int, delta: float, iterations: int) -> np.ndarray:
    """Corollary 4.4: sqrt(|S| / (8 n) ln(4 K |S| |A| / delta)) for K = `iterations`, clipped at 2."""
    if not 0.0 < delta <= 1.0:
        raise ValueError(f"delta must lie in (0, 1], got {delta}")
    if iterations < 1:
        raise ValueError(f"iterations must be at least 1, got {iterations}")
    return _concentration(visits, n_states, np.log(4.0 * iterations * n_states * n_actions / delta))


def bound_cost_term(u: np.ndarray, gamma: float, max_cost: float = 1.0) -> np.ndarray:
    """Eq. (5)'s added cost gamma * beta * u with beta = max_cost / (1 - gamma)."""
    return gamma * max_cost / (1.0 - gamma) * u
