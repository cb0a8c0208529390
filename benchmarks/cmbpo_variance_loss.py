"""Does CMBPO's uncertainty (Eq. 11) follow the model's error? Eq. 10 as written against the
authors' variance terms, fitted afresh on a finished run's real data.

Eq. 13 stops a rollout where the summed Eq. 11 uncertainty crosses its limit, and Eq. 12 mixes
less model data where it is high, so the rule works only as far as Eq. 11 ranks states by how
wrong the model is there. This takes a saved CMBPO run's archive of real transitions, holds out
its last `--test` transitions (the most recent policy's states), and fits one fresh ensemble per
loss on the rest (the run's dynamics settings, the same seed and rows): `eq10` (the paper's Eq. 10
as written), `authors` (the variance term scaled to 0.05 of the mean's MSE and 0.05 times the mean
squared log-variance, the authors' `_mspe_loss`), and any `--variant NAME:RATIO:PENALTY`. On the
held-out transitions it reports, per loss: the elites' one-step error of the state change
(normalised units, summed over the state), the Spearman rank correlation of the per-step Eq. 11
KL with that error and of the members' disagreement (variance of their means) with it, the KL's
mean, median, 99th percentile and maximum, and the log-variance range. Records the CPU.

    python benchmarks/cmbpo_variance_loss.py runs/cmbpo-batch/runs/HalfCheetahSafe-v0/cmbpo-s0 \\
        [--rows 100000] [--test 5000] [--epochs 60] [--out docs/results/raw/cmbpo-variance-loss.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from prudent.models.dynamics import EnsembleDynamics
from prudent.models.uncertainty import mean_pairwise_kl
from prudent.planning.precision import cpu_info
from prudent.render import load_agent
from prudent.train.rundir import write_json

LOSSES = {"eq10": (0.0, 0.0), "authors": (0.05, 0.05)}


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    rank = lambda v: np.argsort(np.argsort(v))  # noqa: E731
    return float(np.corrcoef(rank(x), rank(y))[0, 1])


def measure(model: EnsembleDynamics, obs: torch.Tensor, act: torch.Tensor, nxt: torch.Tensor, rew: torch.Tensor):
    """Held-out figures of a fitted model (module doc)."""
    E, O = model.cfg.members, model.obs_dim
    with torch.no_grad():
        mean, logvar = model.forward_normalized(obs.expand(E, -1, -1), act.expand(E, -1, -1))
        target = model.target_norm.normalize(torch.cat([nxt - obs, rew[:, None]], -1))
        err = ((mean[model.elite_idx].mean(0) - target)[:, :O] ** 2).sum(-1).numpy()
        kl = mean_pairwise_kl(mean[..., :O], logvar[..., :O].exp()).numpy()
        spread = mean[..., :O].var(0).sum(-1).numpy()
    return {
        "error_mean": float(err.mean()),
        "spearman_kl_error": spearman(kl, err),
        "spearman_disagreement_error": spearman(spread, err),
        "kl_mean": float(kl.mean()),
        "kl_median": float(np.median(kl)),
        "kl_p99": float(np.quantile(kl, 0.99)),
        "kl_max": float(kl.max()),
        "logvar_min": float(logvar[..., :O].min()),
        "logvar_max": float(logvar[..., :O].max()),
        "logvar_median": float(logvar[..., :O].median()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished CMBPO run (its checkpoint holds the archive)")
    parser.add_argument("--rows", type=int, default=100_000, help="training transitions: the newest before the test")
    parser.add_argument("--test", type=int, default=5000, help="held-out transitions: the archive's newest")
    parser.add_argument("--epochs", type=int, default=60, help="epochs at most of each fit (early stopping as the run)")
    parser.add_argument("--variant", action="append", default=[], metavar="NAME:RATIO:PENALTY")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg, _env, agent, _, _ = load_agent(args.run)
    if cfg.algo != "cmbpo":
        raise SystemExit(f"{args.run}: a {cfg.algo} run, not CMBPO")
    losses = dict(LOSSES)
    for item in args.variant:
        name, ratio, penalty = item.split(":")
        losses[name] = (float(ratio), float(penalty))
    archive = agent.archive
    n = archive.size
    if n < args.test + 1000:
        raise SystemExit(f"{args.run}: its archive holds {n} transitions, too few for --test {args.test}")
    # oldest first: a full archive (a ring) starts at its write position
    shift = -archive.next if archive.size == archive.capacity else 0
    cols = {k: torch.as_tensor(np.roll(archive[k], shift, axis=0)) for k in ("obs", "act", "next_obs", "reward")}
    test = slice(n - args.test, n)
    train = slice(max(0, n - args.test - args.rows), n - args.test)
    out = {"run": str(args.run), "cpu": cpu_info(), "rows": train.stop - train.start, "test": args.test, "losses": {}}
    for name, (ratio, penalty) in losses.items():
        dyn_cfg = dataclasses.replace(
            agent.dynamics.cfg, variance_loss_ratio=ratio, logvar_penalty=penalty, max_epochs=args.epochs
        )
        model = EnsembleDynamics(agent.dynamics.obs_dim, agent.dynamics.act_dim, dyn_cfg, seed=args.seed)
        start = time.perf_counter()
        fit = model.fit(cols["obs"][train], cols["act"][train], cols["next_obs"][train], cols["reward"][train])
        row = {
            "variance_loss_ratio": ratio,
            "logvar_penalty": penalty,
            "epochs": fit["model/epochs"],
            "fit_s": time.perf_counter() - start,
            **measure(model, cols["obs"][test], cols["act"][test], cols["next_obs"][test], cols["reward"][test]),
        }
        out["losses"][name] = row
        print(
            f"{name}: {row['epochs']} epochs; held-out error {row['error_mean']:.4f}; Spearman(KL, error) "
            f"{row['spearman_kl_error']:.3f}, Spearman(disagreement, error) {row['spearman_disagreement_error']:.3f}; "
            f"KL mean {row['kl_mean']:.2f}, median {row['kl_median']:.2f}, p99 {row['kl_p99']:.1f}, max "
            f"{row['kl_max']:.1f}; log-variance {row['logvar_min']:.1f} to {row['logvar_max']:.1f}",
            flush=True,
        )
    if args.out:
        write_json(args.out, out)


if __name__ == "__main__":
    main()
