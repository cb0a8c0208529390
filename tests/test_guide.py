"""docs/guide.md's Python examples run as they stand, in order, in a fresh directory."""

import re
from pathlib import Path

from prudent import envs

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide.md"


def test_every_guide_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", GUIDE.read_text(), re.S)
    assert len(blocks) == 3
    try:
        for block in blocks:
            exec(compile(block, str(GUIDE), "exec"), {"__name__": "guide"})
    finally:
        from prudent.agents import ALGORITHMS

        ALGORITHMS.pop("priced-cem", None)
        if "NarrowLine-v0" in envs.env_ids():
            envs.unregister("NarrowLine-v0")
    out = capsys.readouterr().out
    assert "finished" in out and "kappa per episode" in out and "ccem finished" in out
    assert (tmp_path / "runs" / "guide-priced" / "summary.json").is_file()
