"""The README's mission example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

from sim.episode import run_episode

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_mission_example_runs(tmp_path):
    text = README.read_text()
    block = re.search(r"```python\n# my_missions.py\n(.*?)```", text, re.S)
    assert block, "README lost its mission example"
    source = tmp_path / "my_missions.py"
    source.write_text(block.group(1))
    episode = run_episode("ball_in_view", tree=f"{source}:approach_only")
    assert episode.summary["outcome"] == "success"


def test_readme_opens_with_the_two_commands():
    text = README.read_text()
    commands = re.findall(r"```bash\n(.*?)\n```", text, re.S)[:2]
    assert "treehound run" in commands[0]
    assert "pytest" in commands[1]
    ci = (README.parent / ".ci" / "run").read_text()
    assert commands[1].strip() in ci
