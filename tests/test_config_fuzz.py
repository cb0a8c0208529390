"""Property-based: random values for every config key, and random `--set` strings, give either a
valid config (and a run that finishes) or one `error:` line; never a traceback.

Seeded (hypothesis' derandomize), so a failure reproduces; the examples are bounded so the
suite stays fast.
"""

import dataclasses
import json

import pytest
import torch
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from prudent.agents import algo_spec
from prudent.cli import main
from prudent.config import describe, from_dict
from prudent.errors import ConfigError
from prudent.train.loop import TrainConfig

# algo, env, settings that keep one episode fast (the fuzzed overrides come after and may change them)
TARGETS = {
    "tabular-cap": ("Gridworld8x8-v0", ["agent.samples=50", "agent.initial_samples=50"]),
    "cap": (
        "ToyPointHazard-v0",
        [
            "env_kwargs={max_episode_steps: 10}",
            "agent.random_episodes=1",
            "agent.planner.samples=20",
            "agent.planner.elites=5",
            "agent.planner.iterations=2",
            "agent.planner.horizon=3",
            "agent.dynamics.hidden=[8]",
            "agent.dynamics.max_epochs=2",
        ],
    ),
    "ppo": ("ToyPointHazard-v0", ["env_kwargs={max_episode_steps: 10}", "agent.steps_per_update=20", "agent.epochs=1"]),
}


def _fields(algo: str) -> dict[str, object]:
    """Every `--set` key of a run of `algo` and its default value."""
    rows = describe(TrainConfig) + describe(algo_spec(algo).config_cls, prefix="agent.")
    skip = ("algo", "env", "agent.threads", "agent.device")  # threads would leak into later tests
    return {key: yaml.safe_load(default) if default != "{}" else {} for key, default, _ in rows if key not in skip}


def _yaml(value: object) -> str:
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


VALUES = st.one_of(
    st.integers(-3, 12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    st.text(max_size=5),
    st.lists(st.integers(-2, 20), max_size=3),
    st.dictionaries(st.sampled_from(["max_episode_steps", "cost_limit", "dt", "x"]), st.integers(-2, 20), max_size=2),
)
RAW = st.sampled_from(["[[", "}{", ": :", "=", "a=b=c", "1e400", ".nan", "-.inf", "''", "!!python/none", "~"])


def _like(default: object) -> st.SearchStrategy:
    """Values of the default's kind, near and past the edges of what is valid."""
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.integers(-2, 12)
    if isinstance(default, float):
        return st.one_of(st.floats(-1.0, 2.0), st.sampled_from([0.0, 1.0, float("nan"), float("inf"), -0.5, 1e6]))
    if isinstance(default, str):
        return st.sampled_from([default, "bogus", "", "auto", "mean", "max", "ts", "relu", "random", "learned"])
    if isinstance(default, list):
        return st.lists(st.integers(-1, 16), max_size=3)
    if isinstance(default, dict):
        return st.dictionaries(st.sampled_from(["max_episode_steps", "cost_limit", "pull", "x"]), VALUES, max_size=2)
    return VALUES


@st.composite
def set_strings(draw: st.DrawFn, algo: str) -> str:
    """A `--set` string: mostly a known key with a value of its kind, sometimes anything at all."""
    fields = _fields(algo)
    mode = draw(st.sampled_from(["typed"] * 7 + ["any value", "any key", "junk"]))
    key = draw(st.text(min_size=1, max_size=8) if mode == "any key" else st.sampled_from(sorted(fields)))
    if mode == "junk":
        return draw(st.one_of(st.text(max_size=12), RAW.map(lambda raw: f"{key}={raw}")))
    value = draw(_like(fields[key]) if mode == "typed" else VALUES)
    return f"{key}={_yaml(value)}"


@pytest.fixture(autouse=True)
def _restore_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize("algo", list(TARGETS))
@settings(max_examples=300, derandomize=True, deadline=None)
@given(data=st.data())
def test_from_dict_either_validates_or_raises_config_error(algo, data):
    cls = algo_spec(algo).config_cls
    fields = {f.name: f for f in dataclasses.fields(cls)}
    picked = data.draw(st.dictionaries(st.sampled_from(sorted(fields)), VALUES, max_size=3))
    try:
        cfg = from_dict(cls, picked, where="agent")
    except ConfigError:
        return
    assert dataclasses.is_dataclass(cfg)


@pytest.mark.parametrize("algo", list(TARGETS))
@settings(max_examples=25, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_set_strings_give_a_run_or_one_error_line(algo, data, tmp_path_factory, capsys):
    env, fast = TARGETS[algo]
    sets = data.draw(st.lists(set_strings(algo), min_size=1, max_size=3))
    out = tmp_path_factory.mktemp("fuzz") / "run"
    argv = ["train", algo, env, "--out", str(out), "--episodes", "2", "--no-progress", "--set", "tensorboard=false"]
    for item in [*fast, *sets]:
        argv += ["--set", item]
    try:
        rc = main(argv)
    except SystemExit as exit_:  # argparse: a --set value it cannot take
        rc = exit_.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc == 0:  # the header and 2 episodes, or fewer where a step budget ended the run
        rows = (out / "progress.csv").read_text().count("\n") - 1
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "finished" and rows == summary["episodes"], sets
        budget = summary["env_steps"] >= int(yaml.safe_load((out / "config.yaml").read_text())["max_env_steps"] or 1e18)
        assert rows == 2 or (rows < 2 and budget), sets
    else:
        lines = [line for line in err.splitlines() if line.strip()]
        assert rc in (1, 2) and lines[0].startswith("error: "), (sets, err)
