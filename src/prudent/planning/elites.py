"""Elite rules: which candidates the CEM refits to. Each is a small pure function.

Every rule takes the candidates' objective values `returns` (N,) and `costs` (N,) and returns the
indices of the elites, a LongTensor of length at most k. Letters: N candidates.
"""

from __future__ import annotations

import torch


def top_k(returns: torch.Tensor, costs: torch.Tensor, k: int, penalty: float = 0.0) -> torch.Tensor:
    """Plain CEM (RCE Algorithm 1): the k best by `returns - penalty * costs` (MPC-CEM's lambda)."""
    return torch.topk(returns - penalty * costs, k).indices


def constrained(
    returns: torch.Tensor,
    costs: torch.Tensor,
    k: int,
    threshold: float,
    min_feasible: int | None = None,
    tie_break: bool = False,
) -> torch.Tensor:
    """Constrained CEM: elites among the feasible candidates (cost <= threshold).

    If at least `min_feasible` candidates are feasible, the up-to-k of highest return among them;
    otherwise the k of lowest cost. `min_feasible = k` is CAP's Algorithm 2 (CCEM); RCE's
    Algorithm 2 fills from the lowest costs only when fewer than its minimum (default 1, i.e. when
    the feasible set is empty) are feasible. With `tie_break`, candidates of equal cost in that
    fallback are ranked by return (RCE's discrete costs tie often; otherwise the tie is arbitrary).
    """
    min_feasible = k if min_feasible is None else min_feasible
    feasible = costs <= threshold
    n_feasible = int(feasible.sum())
    if n_feasible >= max(min_feasible, 1):
        masked = torch.where(feasible, returns, torch.full_like(returns, -torch.inf))
        return torch.topk(masked, min(k, n_feasible)).indices
    if tie_break:
        order = torch.argsort(-returns, stable=True)
        return order[torch.argsort(costs[order], stable=True)][:k]
    return torch.topk(-costs, k).indices
