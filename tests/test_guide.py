"""docs/guide.md's Python examples run as they stand, each in a fresh directory (each block is
self-contained, so they run as separate tests and in parallel under pytest-xdist)."""

import re
from pathlib import Path

import pytest

from prudent import envs

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide.md"
BLOCKS = re.findall(r"```python\n(.*?)```", GUIDE.read_text(), re.S)
# What each block prints when it works, and the files it leaves.
EXPECTED = [
    (["finished", "kappa per episode"], "runs/guide-cap/summary.json"),
    ([], "runs/guide-priced/summary.json"),
    (["ppo-lag finished", "ccem finished"], "runs/guide-ccem/summary.json"),
]


def test_the_guide_has_the_examples_this_test_knows():
    assert len(BLOCKS) == len(EXPECTED)


@pytest.mark.parametrize("index", range(len(EXPECTED)))
def test_a_guide_example_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    try:
        exec(compile(BLOCKS[index], str(GUIDE), "exec"), {"__name__": "guide"})
    finally:
        from prudent.agents import ALGORITHMS

        ALGORITHMS.pop("priced-cem", None)
        if "NarrowLine-v0" in envs.env_ids():
            envs.unregister("NarrowLine-v0")
    words, path = EXPECTED[index]
    out = capsys.readouterr().out
    assert all(word in out for word in words), out
    assert (tmp_path / path).is_file()
