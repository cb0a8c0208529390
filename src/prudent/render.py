"""`prudent render RUN_DIR`: a GIF of a trained agent acting in its environment.

The run's config.yaml and latest checkpoint rebuild the agent; the environment is built with
`render_mode="rgb_array"` (MuJoCo tasks) and one frame is kept per decision. Rendering happens
only here, never during training. On a Linux machine without a display, `prudent.envs.goal`
defaults MUJOCO_GL to egl (offscreen) before MuJoCo is imported.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def render_run(run_dir: Path, out: Path, episodes: int = 1, seed: int = 12345, fps: int = 15) -> Path:
    """Roll out the run's agent for `episodes` episodes and write an animated GIF to `out`."""
    from PIL import Image

    from prudent import envs
    from prudent.agents import algo_spec
    from prudent.seeding import derive_seed
    from prudent.train.loop import load_run_config
    from prudent.train.rundir import CHECKPOINTS, load_checkpoint

    cfg, agent_cfg = load_run_config(run_dir)
    env = envs.make(cfg.env, render_mode="rgb_array", **cfg.env_kwargs)  # ConfigError if it cannot render
    agent = algo_spec(cfg.algo).make_agent(env, agent_cfg, derive_seed(cfg.seed, 0))
    agent.load_state_dict(load_checkpoint(run_dir / CHECKPOINTS)[0]["agent"])
    frames = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=derive_seed(seed, episode))
        frames.append(env.render())
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(agent.act(obs))
            frames.append(env.render())
            done = terminated or truncated
    env.close()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return out
