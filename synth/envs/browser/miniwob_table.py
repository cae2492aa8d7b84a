"""The MiniWoB++ table of ``docs/BROWSERENV.md``, written from the random/scripted-agent CSVs.

``bench/bench_browser.py miniwob`` writes one CSV per run into ``reports/browser/miniwob``; the
50-episode runs (``miniwob50_part*.csv``) take precedence over the earlier 20-episode ones
(``miniwob_part*.csv``), and each row names the file it comes from. Usage::

    python -m synth.envs.browser.miniwob_table [reports/browser/miniwob]
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

HEADER = ("| id | check_env | random episodes | random success | random return | random steps | scripted success | "
          "scripted return | file |")


def miniwob_table(folder: Path) -> str:
    """The markdown table, one row per id in the order of the earlier runs."""
    src: dict[str, tuple[str, object]] = {}
    order: list[str] = []
    for part in ("miniwob_part1.csv", "miniwob_part2.csv"):  # earlier runs: every id, in the docs' order
        for r in pd.read_csv(folder / part).itertuples():
            src[r.env_id] = (part, r)
            order.append(r.env_id)
    for part in ("miniwob50_part1.csv", "miniwob50_part2.csv"):  # 50-episode runs replace them
        if (folder / part).exists():
            src.update({r.env_id: (part, r) for r in pd.read_csv(folder / part).itertuples()})
    rows = [HEADER, "|---|---|---|---|---|---|---|---|---|"]
    for env_id in order:
        f, r = src[env_id]
        name = env_id.removeprefix("BrowserEnv-MiniWoB-").removesuffix("-v0")
        rows.append(f"| `{name}` | {r.check_env} | {r.episodes} | {r.random_success:.2f} | {r.random_return:+.2f} | "
                    f"{r.random_steps:.1f} | {r.scripted_success:.2f} | {r.scripted_return:+.2f} | `{f}` |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(miniwob_table(Path(sys.argv[1] if len(sys.argv) > 1 else "reports/browser/miniwob")))
