"""Every ```python block of docs/LIBRARY.md runs, each in a fresh namespace in its own folder (issue 26)."""

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parent.parent / "docs" / "LIBRARY.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```$", DOC.read_text(), flags=re.S | re.M)


def test_the_page_has_its_examples():
    assert len(BLOCKS) == 8
    # the bar: train, save, load and evaluate a graph, and a soft MoE over a pool, in under 20 lines each
    graph = next(b for b in BLOCKS if "model.save(\"graph\")" in b)
    moe = next(b for b in BLOCKS if "method=\"soft\"" in b and "moe.save" in b)
    assert len(graph.splitlines()) < 20 and len(moe.splitlines()) < 20


@pytest.mark.parametrize("i", range(len(BLOCKS)), ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_block_runs(i, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(BLOCKS[i], f"{DOC.name}[block {i}]", "exec"), {"__name__": "__docs__"})
    assert capsys.readouterr().out  # every block shows something
