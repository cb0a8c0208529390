"""`prudent bench planner`: seconds per planning call of the papers' planner sizes, in float32 and
bfloat16, against this machine's own batched-matmul throughput measured in the same run; and the
agreement of bfloat16 with float32 plans on recorded states of the toy task.

Configurations (untrained ensembles: the cost of a call does not depend on the weights):
- `rce`: RCE paper, 500 samples, horizon 8, 8 iterations, 4 deterministic members of 3 x 1024,
  each candidate through every member (O = 24, A = 2 as PointGoal1).
- `rce-cpu`: the same with hidden width 200.
- `cap`: CAP paper, 500 samples, horizon 30, 5 iterations, 5 Gaussian members of 4 x 200,
  20 particles (4 per member), penalty on (O = 17, A = 6 as HalfCheetah).
"""

from __future__ import annotations

import itertools
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from prudent.models.dynamics import DynamicsConfig, EnsembleDynamics
from prudent.planning import elites
from prudent.planning.cem import cem
from prudent.planning.rollout import RolloutConfig, RolloutFunctions, rollout_scores


@dataclass(frozen=True)
class BenchConfig:
    obs: int
    act: int
    members: int
    hidden: tuple[int, ...]
    head: str
    activation: str
    samples: int
    horizon: int
    iterations: int
    particles: int
    kappa: float


CONFIGS = {
    "rce": BenchConfig(24, 2, 4, (1024, 1024, 1024), "deterministic", "relu", 500, 8, 8, 1, 0.0),
    "rce-cpu": BenchConfig(24, 2, 4, (200, 200, 200), "deterministic", "relu", 500, 8, 8, 1, 0.0),
    "cap": BenchConfig(17, 6, 5, (200, 200, 200, 200), "gaussian", "silu", 500, 30, 5, 4, 1.0),
}


def _step_fns(goal_dims: int) -> RolloutFunctions:
    def reward(s, a, s2):
        return -torch.linalg.vector_norm(s2[..., :goal_dims], dim=-1)

    def cost(s, a, s2):
        return (torch.linalg.vector_norm(s2[..., goal_dims : 2 * goal_dims], dim=-1) < 0.2).float()

    return RolloutFunctions(reward, cost)


def flops_per_call(c: BenchConfig) -> float:
    """Multiply-adds x 2 of the ensemble's layers over one planning call."""
    out = c.obs * (2 if c.head != "deterministic" else 1)
    sizes = [c.obs + c.act, *c.hidden, out]
    per_row = sum(2 * a * b for a, b in itertools.pairwise(sizes))
    rows = c.members * c.particles * c.samples
    return float(per_row * rows * c.horizon * c.iterations)


def matmul_peak(dtype: torch.dtype, members: int, rows: int, width: int, reps: int = 5) -> float:
    """GFLOP/s of (members, rows, width) x (members, width, width) batched matmuls in `dtype`."""
    a = torch.randn(members, rows, width).to(dtype)
    b = torch.randn(members, width, width).to(dtype)
    torch.bmm(a, b)
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        torch.bmm(a, b)
        times.append(time.perf_counter() - start)
    return 2 * members * rows * width * width / statistics.median(times) / 1e9


def planner_call(c: BenchConfig, dtype: torch.dtype, seed: int = 0, device: str = "cpu") -> Callable[[], None]:
    """One full planning call of size `c` (every CEM iteration run) on an untrained ensemble on
    `device`; on a GPU the call waits for the device to finish (as the chosen action's copy to the
    host does in training)."""
    cfg = DynamicsConfig(members=c.members, elites=c.members, hidden=c.hidden, head=c.head, activation=c.activation)
    model = EnsembleDynamics(c.obs, c.act, cfg, seed=seed).to(device)
    weights = model.planning_weights(dtype)
    rollout = RolloutConfig(
        propagation="ts",
        particles=c.particles,
        cost_mode="episode" if c.kappa else "sum",
        cost_reduce="mean" if c.kappa else "max",
    )
    fns = _step_fns(2)
    gen = torch.Generator(device=device).manual_seed(seed)
    obs = torch.randn(c.obs, generator=torch.Generator().manual_seed(seed)).to(device)
    lower, upper = -torch.ones(c.act, device=device), torch.ones(c.act, device=device)
    rule = lambda r, k: elites.constrained(r, k, k=max(5, c.samples // 10), threshold=1.0)  # noqa: E731

    def objective(x):
        return rollout_scores(model, weights, obs, x, fns, rollout, gen, c.kappa, 100.0)

    @torch.no_grad()
    def call() -> None:
        result = cem(
            objective,
            torch.zeros(c.horizon, c.act, device=device),
            torch.full((c.horizon, c.act), 0.5, device=device),
            lower,
            upper,
            rule,
            c.samples,
            c.iterations,
            generator=gen,
        )
        result.plan[0].cpu()

    return call


def time_planner(c: BenchConfig, dtype: torch.dtype, repeats: int, device: str = "cpu") -> float:
    """Median seconds per planning call, after one warm-up call."""
    call = planner_call(c, dtype, device=device)
    call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def precision_agreement(states: int = 20, seed: int = 0) -> dict:
    """bfloat16 vs float32 plans from recorded toy states with identical random streams."""
    from prudent import envs
    from prudent.agents.mpc import MPCAgent
    from prudent.train.loop import resolve_config

    _, acfg = resolve_config("cap", "ToyPointHazard-v0")
    env = envs.make("ToyPointHazard-v0")
    agent = MPCAgent(env, acfg, seed)
    rng = np.random.default_rng(seed)
    recorded = []
    for episode in range(3):
        obs, _ = env.reset(seed=episode)
        for _ in range(100):
            act = rng.uniform(-1, 1, 2).astype(np.float32)
            nxt, r, _, _, info = env.step(act)
            agent.observe(obs, act, r, info["cost"], nxt, False)
            recorded.append(obs)
            obs = nxt
    agent.fit()
    picks = rng.choice(len(recorded), states, replace=False)
    action_diff, return_diff = [], []
    for i in picks:
        results = {}
        for dtype in (torch.float32, torch.bfloat16):
            agent.dtype = dtype
            agent.generator.manual_seed(1000 + int(i))
            agent.warm.reset()
            results[dtype] = agent.plan(torch.as_tensor(recorded[i]))
        a32, a16 = results[torch.float32], results[torch.bfloat16]
        action_diff.append(float((a32.plan[0] - a16.plan[0]).abs().max()))
        return_diff.append(abs(a32.elite_return - a16.elite_return) / max(abs(a32.elite_return), 1e-3))
    return {
        "states": states,
        "first_action_max_abs_diff": {"mean": float(np.mean(action_diff)), "max": float(np.max(action_diff))},
        "elite_return_rel_diff": {"mean": float(np.mean(return_diff)), "max": float(np.max(return_diff))},
    }


def planner_benchmark(
    names: list[str],
    repeats: int = 3,
    threads: int = 2,
    device: str = "cpu",
    report: Callable[[str], None] | None = None,
) -> dict:
    """Per configuration: seconds per call in float32 and bfloat16 on `device`, and (on the CPU)
    the share of the machine's batched-matmul rate the planner reaches. `report` is told each
    configuration and precision as its timing starts (a progress line)."""
    from prudent.planning.precision import cpu_info

    torch.set_num_threads(threads)
    out: dict = {"threads": threads, "repeats": repeats, "device": device, "cpu": cpu_info(), "configs": {}}
    if device != "cpu":
        out["gpu"] = torch.cuda.get_device_name(torch.device(device))
    for index, name in enumerate(names):
        c = CONFIGS[name]
        rows = c.members * c.particles * c.samples
        entry = {"config": vars(c) | {"hidden": list(c.hidden)}, "gflop_per_call": flops_per_call(c) / 1e9}
        for dtype_name, dtype in (("float32", torch.float32), ("bfloat16", torch.bfloat16)):
            if report is not None:
                done = 2 * index + (dtype_name == "bfloat16")
                report(f"bench {name} {dtype_name} ({done + 1}/{2 * len(names)}): {repeats + 1} planning calls")
            seconds = time_planner(c, dtype, repeats, device)
            achieved = flops_per_call(c) / seconds / 1e9
            entry[dtype_name] = {
                "seconds_per_call": seconds,
                "candidate_steps_per_s": c.samples * c.horizon * c.iterations / seconds,
                "achieved_gflops": achieved,
            }
            if device == "cpu":
                peak = matmul_peak(dtype, c.members, rows // c.members, max(c.hidden))
                entry[dtype_name] |= {"machine_matmul_gflops": peak, "share_of_machine": achieved / peak}
        entry["bfloat16_speedup"] = entry["float32"]["seconds_per_call"] / entry["bfloat16"]["seconds_per_call"]
        out["configs"][name] = entry
    return out
