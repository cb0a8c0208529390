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
    """Constrained CEM: elites among the feasible candidates (cost <= threshold), best first.

    - At least `min_feasible` (at most k) feasible: the up-to-k of highest return among them.
    - Fewer, but some: all of them (highest return first), topped up to `min_feasible` elites with
      the infeasible candidates of lowest cost. With `min_feasible = k` this is CAP's Algorithm 2
      (CCEM: the k of lowest cost); with RCE's minimum of 5 a few feasible plans are not outweighed
      by many infeasible ones (the RCE authors' code also refits on 5 there, filled from the
      lowest costs, which repeats the feasible ones).
    - None: the k of lowest cost (RCE Algorithm 2, line 6).

    With `tie_break`, infeasible candidates of equal cost are ranked by return (RCE's discrete
    costs tie often; otherwise the tie is arbitrary).
    """
    min_feasible = min(max(k if min_feasible is None else min_feasible, 1), k)  # never more elites than k
    feasible = costs <= threshold
    n_feasible = int(feasible.sum())
    if n_feasible >= min_feasible:
        masked = torch.where(feasible, returns, torch.full_like(returns, -torch.inf))
        return torch.topk(masked, min(k, n_feasible)).indices
    if n_feasible:
        best = torch.where(feasible)[0]
        best = best[torch.argsort(returns[best], descending=True, stable=True)]
        rest = torch.where(~feasible)[0]
        if tie_break:  # equal costs by return
            rest = rest[torch.argsort(-returns[rest], stable=True)]
        rest = rest[torch.argsort(costs[rest], stable=True)][: min_feasible - n_feasible]
        return torch.cat([best, rest])
    if tie_break:
        order = torch.argsort(-returns, stable=True)
        return order[torch.argsort(costs[order], stable=True)][:k]
    return torch.topk(-costs, k).indices
