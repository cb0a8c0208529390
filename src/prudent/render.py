"""`prudent eval RUN_DIR` and `prudent render RUN_DIR`: fresh episodes of a trained run's agent.

The run's config.yaml and newest usable checkpoint rebuild the agent: MPC agents plan with the
saved models, policies act deterministically (their mean; the tabular LP policy is stochastic by
nature and keeps sampling). Episode k is reset with a seed derived from (`seed`, k), so an
evaluation is reproducible and, with the default seed, never repeats a training episode's reset.
`evaluate` writes RUN_DIR/eval.json (return, cost, violation and length per episode, and their
means) and, with `render`, an animated GIF of one frame per decision (`render_mode="rgb_array"`).
With `model_quality`, an agent that predicts its next step (`predict_step(action) -> (reward,
cost)`: the MPC agents' and CMBPO's ensembles at their members' mean next state, the latent model
of `cap-visual`) has each prediction recorded beside the real reward and cost: a figure of both
along the episodes and their errors in eval.json.
Rendering happens only here, never during training; on a Linux machine without a display,
`prudent.envs.goal` defaults MUJOCO_GL to egl (offscreen) before MuJoCo is imported.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from prudent.errors import CheckpointError, ConfigError

EVAL_SEED = 12345
EVAL_KEYS = ("agent", "env_kwargs")  # the config keys that eval --set changes: the agent's and the env's


def _act(agent: Any, obs: Any, deterministic: bool) -> Any:
    """The agent's action for one observation (vectorised agents act on a batch of one)."""
    if getattr(agent, "vectorized", False):
        return agent.act(np.asarray(obs)[None], deterministic=deterministic)[0]
    return agent.act(obs, deterministic=deterministic)


def check_eval_overrides(overrides: list[str] | tuple) -> None:
    """Refuse an eval override of a key that eval does not apply (anything but agent.* and env_kwargs)."""
    from prudent.config import parse_overrides

    for key in parse_overrides(overrides):
        if key not in EVAL_KEYS:
            raise ConfigError(
                f"--set {key}: eval --set changes agent.* and env_kwargs only; use --episodes / --seed "
                "for the evaluation's episodes and the seed of their resets"
            )


def _first_mismatch(err: Exception) -> str:
    """The first line of a failed load_state_dict that names a key (not torch's `Error(s) in loading` header)."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    named = [line for line in lines if not line.startswith("Error(s) in loading state_dict")]
    first = (named or lines or [type(err).__name__])[0]
    listed = re.match(r"(Missing|Unexpected) key\(s\) in state_dict: (.*)", first)  # "a", "b", ...
    if listed and (keys := re.findall(r'"([^"]+)"', listed[2])):
        more = f" (and {len(keys) - 1} more)" if len(keys) > 1 else ""
        return f"{listed[1].lower()} key '{keys[0]}'{more}"
    return first[:300]


def random_phase(agent: Any) -> str | None:
    """Why the agent acts uniformly at random (in its random episodes, or with no trained model), else None."""
    if not getattr(agent, "acting_randomly", False):
        return None
    done, planned = agent.episodes, agent.cfg.random_episodes
    if done < planned:
        return f"the agent has {done} of its {planned} random episodes and acts uniformly at random"
    return "the agent's model is not trained yet: it acts uniformly at random"


def load_agent(
    run_dir: Path, render_mode: str | None = None, overrides: list[str] | tuple = ()
) -> tuple[Any, Any, Any, dict, Path]:
    """A saved run's agent on a fresh env: (train config, env, agent, checkpoint, its path), the
    agent rebuilt from config.yaml (with `overrides`, KEY=VALUE, e.g. another planner setting) and
    loaded from the newest usable checkpoint."""
    from prudent import envs
    from prudent.agents import algo_spec
    from prudent.seeding import derive_seed
    from prudent.train.loop import load_run_config
    from prudent.train.rundir import CHECKPOINTS, load_checkpoint

    check_eval_overrides(overrides)
    cfg, agent_cfg = load_run_config(Path(run_dir), overrides)
    checkpoint, path = load_checkpoint(Path(run_dir) / CHECKPOINTS)
    kwargs = {**cfg.env_kwargs, **({"render_mode": render_mode} if render_mode else {})}
    env = envs.make(cfg.env, **kwargs)  # ConfigError if it cannot render
    agent = algo_spec(cfg.algo).make_agent(env, agent_cfg, derive_seed(cfg.seed, 0))
    try:
        agent.load_state_dict(checkpoint["agent"])
    except (RuntimeError, KeyError, ValueError) as err:
        if not overrides:
            raise CheckpointError(
                f"run {run_dir}: its checkpoint {path.name} does not match its config.yaml ({_why_mismatch(run_dir)}): "
                f"{_first_mismatch(err)}"
            ) from None
        raise ConfigError(
            f"{path} does not load into the agent as overridden ({', '.join(overrides)}): override only "
            f"settings that leave the saved networks' shapes alone, e.g. agent.planner.* ({err})"
        ) from err
    return cfg, env, agent, checkpoint, path


def _why_mismatch(run_dir: Path) -> str:
    """The likely cause of a checkpoint that does not load into its own run's agent: code other than
    this (the last code summary.json names) or an edited or cut-short file."""
    from prudent.train.loop import code_version
    from prudent.train.rundir import read_summary

    codes = [m.get("code") for m in read_summary(Path(run_dir)).get("machines", []) if m.get("code")]
    here = code_version()
    if codes and codes[-1].removesuffix("+changes") != here.removesuffix("+changes"):
        return f"the run was made by code {codes[-1]} and this is {here}: the agent changed since, or a file was edited"
    return "was it edited or cut short?"


def evaluate(
    run_dir: Path,
    episodes: int = 10,
    seed: int = EVAL_SEED,
    render: Path | None = None,
    deterministic: bool = True,
    fps: int = 15,
    record: bool = True,
    model_quality: Path | None = None,
    overrides: list[str] | tuple = (),
    progress: bool = False,
    out: Path | None = None,
    render_flag: str = "--render",
) -> dict:
    """Run `episodes` fresh episodes of the run's agent (its config with `overrides` on top);
    returns (and, if `record`, writes to `out`, by default the run's eval.json) the per-episode and
    mean return, cost (J_c) and violations. `render_flag` is the option that errors about `render` name."""
    from prudent.seeding import derive_seed
    from prudent.train.progress import progress_bar
    from prudent.train.rundir import check_output_path, warn, write_json

    run_dir = Path(run_dir)
    cfg, env, agent, checkpoint, path = load_agent(run_dir, "rgb_array" if render else None, overrides)
    if (random := random_phase(agent)) is not None:
        warn(f"{run_dir}: {random}; this evaluation scores a random policy")
    if model_quality is not None and not hasattr(agent, "predict_step"):
        raise ConfigError(
            f"{cfg.algo} has no model to predict its next step; --model-quality works for the "
            "model-based agents (the MPC agents, cmbpo, cap-visual)"
        )
    json_out = check_output_path(Path(out) if out is not None else run_dir / "eval.json", "--json") if record else None
    for what, target in ((render_flag, render), ("--model-quality", model_quality)):
        if target is not None:  # before the episodes: an unwritable path would lose them at the end
            check_output_path(Path(target), what)
    limit, discount = env.unwrapped.cost_limit, env.unwrapped.cost_discount
    rows, frames, steps = [], [], []
    with progress_bar(f"eval {cfg.algo} on {cfg.env}", episodes, enabled=progress) as advance:
        for k in range(episodes):
            obs, _ = env.reset(seed=derive_seed(seed, k))
            if hasattr(agent, "reset_episode"):  # planners: the warm start (and a latent filter) begin afresh
                agent.reset_episode()
            frames += [env.render()] if render else []
            ret, cost, length, done = 0.0, 0.0, 0, False
            while not done:
                action = _act(agent, obs, deterministic)
                predicted = agent.predict_step(action) if model_quality is not None else None
                obs, reward, terminated, truncated, info = env.step(action)
                if predicted is not None:
                    steps.append((k + 1, *predicted, float(reward), float(info["cost"])))
                ret += float(reward)
                cost += discount**length * float(info["cost"])
                length += 1
                done = terminated or truncated
                frames += [env.render()] if render else []
            rows.append({"episode": k + 1, "return": ret, "cost": cost, "violation": cost > limit, "length": length})
            advance(status=f"return {ret:.4g}, cost {cost:.4g}")
    env.close()
    summary = {
        "run": str(run_dir),
        "algo": cfg.algo,
        "env": cfg.env,
        "checkpoint": path.name,
        "trained_episodes": int(checkpoint["loop"]["episode"]),
        "seed": seed,
        "deterministic": deterministic,
        "overrides": list(overrides),
        "random_policy": random,  # why the agent acted uniformly at random, else None
        "cost_limit": limit,
        "episodes": rows,
        "mean": {k: float(np.mean([r[k] for r in rows])) for k in ("return", "cost", "length")},
        "violations": int(sum(r["violation"] for r in rows)),
    }
    if model_quality is not None:
        summary["model_quality"] = _plot_model_quality(np.array(steps, dtype=float), Path(model_quality))
    if json_out is not None:
        write_json(json_out, summary)
    if render:
        _write_gif(frames, Path(render), fps)
    return summary


def _plot_model_quality(steps: np.ndarray, out: Path) -> dict:
    """steps (T, 5): episode, predicted reward, predicted cost, real reward, real cost. Draws both
    pairs along the steps; returns the errors and correlations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if len(steps) == 0:
        raise ConfigError("no step was predicted: the agent's model is not trained yet")
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    stats = {"figure": str(out), "steps": len(steps)}
    for ax, (name, pred, real) in zip(axes, (("reward", 1, 3), ("cost", 2, 4)), strict=True):
        ax.plot(steps[:, real], color="black", lw=1, label=f"real {name}")
        ax.plot(steps[:, pred], color="tab:blue", lw=1, label=f"predicted {name}")
        ax.set_ylabel(name)
        ax.legend(loc="upper right", fontsize=8)
        error = steps[:, pred] - steps[:, real]
        corr = np.corrcoef(steps[:, pred], steps[:, real])[0, 1] if steps[:, real].std() > 0 else float("nan")
        stats[name] = {"mae": float(np.abs(error).mean()), "bias": float(error.mean()), "correlation": float(corr)}
    axes[-1].set_xlabel("step (all evaluated episodes in turn)")
    fig.suptitle("one-step predictions of the model against the real episode")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return stats


def _write_gif(frames: list, out: Path, fps: int) -> None:
    from PIL import Image

    out.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def render_run(run_dir: Path, out: Path, episodes: int = 1, seed: int = EVAL_SEED, fps: int = 15) -> Path:
    """`prudent render`: an animated GIF of `episodes` fresh episodes of the run's agent."""
    evaluate(run_dir, episodes, seed, render=out, fps=fps, record=False, render_flag="--out")
    return Path(out)
