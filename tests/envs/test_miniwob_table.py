"""The docs' MiniWoB++ table: 50-episode rows replace the earlier ones, the earlier order is kept."""

import pandas as pd

from synth.envs.browser.miniwob_table import miniwob_table


def _csv(path, ids, episodes):
    pd.DataFrame({"env_id": [f"BrowserEnv-MiniWoB-{i}-v0" for i in ids], "check_env": "pass", "episodes": episodes,
                  "random_success": 0.5, "random_return": -0.25, "random_steps": 12.0, "scripted_success": 1.0,
                  "scripted_return": 0.8}).to_csv(path, index=False)


def test_fifty_episode_rows_replace_earlier_ones(tmp_path):
    _csv(tmp_path / "miniwob_part1.csv", ["click-test", "click-button"], 20)
    _csv(tmp_path / "miniwob_part2.csv", ["enter-text"], 20)
    _csv(tmp_path / "miniwob50_part2.csv", ["click-button"], 50)
    rows = miniwob_table(tmp_path).splitlines()[2:]
    assert [r.split(" | ")[0] for r in rows] == ["| `click-test`", "| `click-button`", "| `enter-text`"]
    assert rows[1].endswith("| 50 | 0.50 | -0.25 | 12.0 | 1.00 | +0.80 | `miniwob50_part2.csv` |")
    assert rows[2].endswith("`miniwob_part2.csv` |")
