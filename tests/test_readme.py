"""Every `prudent` command of the README's command-line block runs as written on a fresh clone.

Each command runs in order, in a fresh directory, with only its budget shrunk (fewer episodes,
seeds and simulations; smaller models and planners through `--set`). A command this test does not
know fails it, so the README and this table change together.
"""

import re
import shlex
from pathlib import Path

from prudent.cli import main
from small import SMALL_MPC, SMALL_VISUAL

README = Path(__file__).resolve().parents[1] / "README.md"
TINY_MPC = [arg for item in (*SMALL_MPC, "agent.pretrain_epochs=1") for arg in ("--set", item)]
ONE_SEED = ["--seeds", "1", "--workers", "1"]
TINY_VISUAL = [arg for item in SMALL_VISUAL for arg in ("--set", item)]
TINY_CMBPO = [  # 200-step episodes, a short exploration, a small batch, model and policy
    arg
    for item in (
        "env_kwargs={episode_steps: 200}",
        "agent.exploration_steps=200",
        "agent.batch_size=1000",
        "agent.min_real=100",
        "agent.first_fit_epochs=5",
        "agent.dynamics.hidden=[16]",
        "agent.dynamics.max_epochs=2",
        "agent.rollout_starts=100",
        "agent.calibration_starts=100",
        "agent.policy_hidden=[16]",
        "agent.value_minibatch=256",
    )
    for arg in ("--set", item)
]
# README command -> (substitutions, extra arguments)
SHRINK: dict[str, tuple[dict[str, str], list[str]]] = {
    "prudent list": ({}, []),
    "prudent config tabular-cap": ({}, []),
    "prudent train tabular-cap Gridworld8x8-v0 --out runs/cap0 --set agent.kappa_lr=0.2 --episodes 310": (
        {"--episodes 310": "--episodes 2"},
        ["--set", "agent.samples=50", "--set", "agent.initial_samples=50"],
    ),
    "prudent train --resume runs/cap0 --episodes 400": ({"--episodes 400": "--episodes 3"}, []),
    "prudent train tabular-cap Gridworld8x8-v0 --out runs/cap1 --seed 1 --set agent.kappa_lr=0.2 --episodes 310": (
        {"--episodes 310": "--episodes 2"},
        ["--set", "agent.samples=50", "--set", "agent.initial_samples=50"],
    ),
    "prudent plot runs/cap0 runs/cap1 --metrics return,cost,kappa --out curves.png": ({}, []),
    "prudent reproduce cap-gridworld --simulations 100 --iterations 30 --samples 500 --out runs/cap-gridworld": (
        {"--simulations 100": "--simulations 2", "--iterations 30": "--iterations 2", "--samples 500": "--samples 100"},
        ["--workers", "1"],
    ),
    "prudent plot runs/cap-gridworld --metrics return,cost,cum_violations,kappa --out fig1.png": ({}, []),
    "prudent train rce ToyPointHazard-v0 --out runs/rce0": (
        {},
        ["--episodes", "4", "--set", "env_kwargs={max_episode_steps: 30}", *TINY_MPC],
    ),
    "prudent reproduce mpc-toy --seeds 3 --episodes 15 --out runs/mpc-toy": (
        {"--seeds 3": "--seeds 1", "--episodes 15": "--episodes 4"},
        ["--workers", "1", "--set", "env_kwargs={max_episode_steps: 20}", *TINY_MPC],
    ),
    "prudent plot runs/mpc-toy/runs/rce-s0 runs/mpc-toy/runs/rce-s1 runs/mpc-toy/runs/rce-s2 --bands --out rce.png": (
        {" runs/mpc-toy/runs/rce-s1 runs/mpc-toy/runs/rce-s2": ""},  # the one seed the shrunk reproduction ran
        [],
    ),
    "prudent bench planner --out planner.json": ({}, ["--configs", "rce-cpu", "--repeats", "1", "--no-agreement"]),
    "prudent reproduce rce-goal --tasks PointGoal1-v0,CarGoal1-v0 --seeds 3": (
        {"--seeds 3": "--seeds 1"},
        ["--episodes", "1", "--workers", "1", "--set", "agent.pretrain_episodes=2", *TINY_MPC],
    ),
    "prudent render runs/rce0": ({}, []),
    "prudent eval runs/rce0 --episodes 5": ({"--episodes 5": "--episodes 1"}, []),
    "prudent reproduce cap-halfcheetah --seeds 3 --episodes 100 --preset cpu": (
        {"--seeds 3": "--seeds 1", "--episodes 100": "--episodes 1"},
        ["--workers", "1", "--methods", "cap,pets", *TINY_MPC],
    ),
    "prudent reproduce cap-halfcheetah --seeds 1,2 --methods cap,kappa-0": (
        {"--seeds 1,2": "--seeds 1,"},
        ["--episodes", "1", "--workers", "1", *TINY_MPC],
    ),
    (
        "prudent reproduce model-free --env HalfCheetahVelocity-v0 --algos ppo,ppo-lag,focops --episodes 200 "
        "--set agent.num_envs=4 --out runs/mf-cheetah"
    ): ({"--episodes 200": "--episodes 1", "--algos ppo,ppo-lag,focops": "--algos ppo"}, ONE_SEED),
    "prudent train ppo-lag HalfCheetahVelocity-v0 --set agent.num_envs=4": ({}, ["--episodes", "1"]),
    "prudent train cmbpo HalfCheetahSafe-v0 --out runs/cmbpo0": ({}, ["--episodes", "3", *TINY_CMBPO]),
    "prudent reproduce cmbpo --tasks HalfCheetahSafe-v0 --methods cmbpo,cpo --seeds 3": (
        {"--methods cmbpo,cpo": "--methods cmbpo", "--seeds 3": "--seeds 1"},
        ["--episodes", "3", "--workers", "1", *TINY_CMBPO],
    ),
    "prudent reproduce cmbpo --methods cmbpo,cmbpo-no-alpha,cmbpo-schedule1,cmbpo-schedule2 --seeds 2": (
        {"--seeds 2": "--seeds 1", ",cmbpo-schedule1,cmbpo-schedule2": ",cmbpo-schedule1"},
        ["--episodes", "3", "--workers", "1", *TINY_CMBPO],
    ),
    "prudent reproduce cap-carracing --seeds 3 --preset cpu": (
        {"--seeds 3": "--seeds 1"},
        ["--episodes", "2", "--workers", "1", "--methods", "cap", *TINY_VISUAL],
    ),
    "prudent eval runs/rce0 --episodes 1 --model-quality quality.png": ({}, []),
    "prudent eval runs/rce0 --episodes 1 --set agent.planner.iterations=2": ({}, []),
    "prudent status runs": ({}, []),
    "prudent reproduce model-free --env ToyPointHazard-v0 --seeds 3 --out runs/mf-toy": (
        {"--seeds 3": "--seeds 1"},
        ["--episodes", "2", "--workers", "1", "--set", "env_kwargs={max_episode_steps: 20}"],
    ),
}


def readme_commands() -> list[str]:
    """The `prudent ...` lines of the README's ```bash blocks, comments stripped."""
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(), re.S)
    lines = [re.split(r"\s#\s", line)[0].strip() for block in blocks for line in block.splitlines()]
    return [line for line in lines if line.startswith("prudent ")]


def test_this_table_knows_every_readme_command():
    assert set(readme_commands()) == set(SHRINK), set(readme_commands()) ^ set(SHRINK)


def test_every_readme_command_runs_as_written(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for command in readme_commands():
        substitutions, extra = SHRINK[command]
        shrunk = command
        for old, new in substitutions.items():
            assert old in shrunk, (command, old)
            shrunk = shrunk.replace(old, new)
        argv = [*shlex.split(shrunk)[1:], *extra]
        if argv[0] in ("train", "reproduce"):
            argv.append("--no-progress")
        rc = main(argv)
        assert rc == 0, (command, capsys.readouterr().err[-2000:])
    assert (tmp_path / "curves.png").stat().st_size > 1000 and (tmp_path / "runs/rce0/render.gif").is_file()
    assert (tmp_path / "quality.png").stat().st_size > 1000  # the RCE agent's one-step predictions


def test_the_readme_error_example_is_what_the_cli_prints(capsys):
    text = README.read_text()
    shown = re.search(r"\$ (prudent train tabular-cap [^\n]*)\n(error: [^\n]*)", text)
    assert shown, "the README's error example"
    assert main([*shlex.split(shown.group(1))[1:], "--no-progress"]) == 2
    printed, expected = capsys.readouterr().err.strip(), shown.group(2)
    if expected.endswith(", ..."):  # the README shortens the list of valid choices
        printed, expected = printed[: len(expected) - 5], expected[:-5]
    assert printed == expected
