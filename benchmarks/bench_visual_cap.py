"""Seconds per Car-Racing episode of visual CAP, split into its parts, for the `paper` and `cpu`
presets of `prudent reproduce cap-carracing`, measured in one run: an env decision (two frames and
the 64 x 64 observation), a planning call, and a gradient step of the model and the ensemble; an
episode is 500 decisions and `train_steps` gradient steps.

The model is untrained (the work of each part does not depend on the weights); the chunks come
from two random episodes.

    python benchmarks/bench_visual_cap.py [--threads 1] [--out docs/results/raw/visual-cap-episode.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from prudent import envs
from prudent.agents.base import EpisodeStats
from prudent.agents.visual_cap import VisualCAPAgent
from prudent.experiments.cap_carracing import ENV_ID, PRESETS
from prudent.planning.precision import cpu_info
from prudent.train.loop import resolve_config

DECISIONS = 500  # 1000 frames at an action repeat of 2


def measure(overrides: list[str], plan_calls: int, train_steps: int) -> dict:
    _, cfg = resolve_config("cap-visual", ENV_ID, overrides=overrides)
    per_episode = cfg.train_steps
    _, cfg = resolve_config("cap-visual", ENV_ID, overrides=[*overrides, "agent.train_steps=0"])
    env = envs.make(ENV_ID)
    agent = VisualCAPAgent(env, cfg, seed=0)
    rng = np.random.default_rng(0)
    start, decisions = time.perf_counter(), 0
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        for _ in range(100):
            action = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
            nxt, reward, terminated, _, info = env.step(action)
            agent.observe(obs, action, reward, info["cost"], nxt, terminated)
            obs, decisions = nxt, decisions + 1
        agent.update(EpisodeStats(0.0, 0.0, 100, 100 * (episode + 1)))  # stores the episode; no training
    env_s = (time.perf_counter() - start) / decisions
    agent.train(1)  # warm-up (oneDNN kernel choice)
    start = time.perf_counter()
    agent.train(train_steps)
    step_s = (time.perf_counter() - start) / train_steps
    agent.filter(obs)
    agent.plan()  # warm-up
    start = time.perf_counter()
    for _ in range(plan_calls):
        agent.filter(obs)
        agent.plan()
    plan_s = (time.perf_counter() - start) / plan_calls
    p = cfg.planner
    return {
        "env_decision_s": env_s,
        "plan_s": plan_s,
        "train_step_s": step_s,
        "train_steps_per_episode": per_episode,
        "latent_steps_per_decision": p.samples * p.horizon * p.iterations,
        "dtype": str(agent.dtype).replace("torch.", ""),
        "episode_s": DECISIONS * (env_s + plan_s) + per_episode * step_s,
        "episode_plan_s": DECISIONS * plan_s,
        "episode_train_s": per_episode * step_s,
        "episode_env_s": DECISIONS * env_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--presets", nargs="+", default=list(PRESETS))
    parser.add_argument("--plan-calls", type=int, default=3)
    parser.add_argument("--train-steps", type=int, default=2)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    result = {"date": time.strftime("%Y-%m-%d"), "cpu": cpu_info(), "threads": args.threads, "presets": {}}
    for name in args.presets:
        overrides = [*PRESETS[name], f"agent.threads={args.threads}", "agent.random_episodes=0"]
        timing = measure(overrides, args.plan_calls, args.train_steps)
        result["presets"][name] = {"overrides": PRESETS[name], **timing}
        print(json.dumps({name: result["presets"][name]}), flush=True)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
