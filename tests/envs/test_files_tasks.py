"""FilesEnv's pure parts on hand-made inputs: tree generation, diffs, hashes, task verdicts."""

from __future__ import annotations

import os

import numpy as np
import pytest

from synth.envs.common import is_chord, key_op
from synth.envs.files.sandbox import Entry, diff, generate_tree, hash_tree, snapshot
from synth.envs.files.tasks import Goal, Item, View, make_task
from synth.errors import ConfigError

pytestmark = pytest.mark.files


def test_tree_is_a_function_of_the_seed(tmp_path):
    for name in "abc":
        (tmp_path / name).mkdir()
    a = generate_tree(tmp_path / "a", np.random.default_rng(7))
    b = generate_tree(tmp_path / "b", np.random.default_rng(7))
    c = generate_tree(tmp_path / "c", np.random.default_rng(8))
    assert a == b and a != c
    assert hash_tree(tmp_path / "a") == hash_tree(tmp_path / "b")
    names = [p.rsplit("/", 1)[-1] for p in a]
    assert len(names) == len(set(names))  # a name alone says which item a goal means
    assert sum(e.kind == "dir" for e in a.values()) == 21
    assert max(p.count("/") for p, e in a.items() if e.kind == "dir") == 2  # depth 3
    # At most six rows a folder: the view never scrolls.
    parents = [p.rsplit("/", 1)[0] if "/" in p else "" for p in a]
    assert max(parents.count(q) for q in set(parents)) <= 6


def test_snapshot_diff_and_hash_see_every_change(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x.txt").write_text("one")
    (tmp_path / ".hidden").mkdir()
    old = snapshot(tmp_path)
    assert set(old) == {"d", "d/x.txt"} and old["d"] == Entry("dir")
    h0 = hash_tree(tmp_path)
    (tmp_path / "d" / "x.txt").write_text("two")
    (tmp_path / "y.md").write_text("new")
    os.remove(tmp_path / "d" / "x.txt")
    new = snapshot(tmp_path)
    assert diff(old, new) == {"added": ["y.md"], "removed": ["d/x.txt"], "changed": []}
    assert hash_tree(tmp_path) != h0
    h1 = hash_tree(tmp_path)
    os.utime(tmp_path / "y.md", (1, 1))
    assert hash_tree(tmp_path) != h1  # a touched mtime is a change too


def _tree(**files):
    return {p: (Entry("dir") if v is None else Entry("file", 1, v)) for p, v in files.items()}


def test_copy_move_delete_verdicts():
    copy, move = make_task("copy", 0), make_task("move", 0)
    goal = Goal("copy", "", source="a.txt", target="z", digest="h")
    view = View(ok=True)
    before = _tree(**{"a.txt": "h", "z": None})
    assert not copy.judge(goal, before, view).success
    copied = _tree(**{"a.txt": "h", "z": None, "z/a.txt": "h"})
    assert copy.judge(goal, copied, view).success and not move.judge(goal, copied, view).success
    moved = _tree(**{"z": None, "z/a.txt": "h"})
    assert move.judge(goal, moved, view).success and not copy.judge(goal, moved, view).success
    wrong = _tree(**{"z": None, "z/a.txt": "other"})  # same name, other content
    out = move.judge(goal, wrong, view)
    assert not out.success and out.terminated  # the file is lost: the goal is unreachable
    delete = make_task("delete", 0)
    dgoal = Goal("delete", "", source="a.txt", keep=("b.txt",))
    assert delete.judge(dgoal, _tree(**{"b.txt": "x"}), view).success
    out = delete.judge(dgoal, _tree(), view)
    assert out.terminated and not out.success  # deleted the other file too


def test_open_and_select_verdicts_read_the_view():
    view = View(folder="docs", path="/home/user/docs", ok=True,
                items=(Item("a.txt", (0, 0, 10, 10), True), Item("b.txt", (0, 10, 10, 10))))
    assert make_task("open", 2).judge(Goal("open", "", source="docs"), {}, view).success
    sel = make_task("select", 2)
    assert sel.judge(Goal("select", "", source="docs/a.txt"), {}, view).success
    assert not sel.judge(Goal("select", "", source="docs/b.txt"), {}, view).success
    assert view.item_at(5, 15) == "b.txt" and view.item_at(5, 40) == ""


def test_setup_is_seeded_and_levels_move_the_target(tmp_path):
    (tmp_path / "t").mkdir()
    tree = generate_tree(tmp_path / "t", np.random.default_rng(0))
    g0 = make_task("open", 0).setup(tree, np.random.default_rng(1))
    g0b = make_task("open", 0).setup(tree, np.random.default_rng(1))
    g3 = make_task("open", 3).setup(tree, np.random.default_rng(1))
    assert g0 == g0b and g0.cursor_on == g0.source and g3.cursor_on == ""
    assert g3.source.count("/") == 2 and tree[g3.source].kind == "dir"
    find = make_task("find", 1).setup(tree, np.random.default_rng(2))
    assert find.source.count("/") == 3 and not find.source.startswith(find.target + "/")


def test_bad_task_and_level_and_chords():
    with pytest.raises(ConfigError, match="Did you mean: `delete`"):
        make_task("delet")
    with pytest.raises(ConfigError, match="levels 0..2"):
        make_task("copy", 3)
    assert is_chord("ctrl+shift+n") and not is_chord("a+b") and not is_chord("c++")
    assert key_op("ctrl+c").kind == "key" and key_op("F2").kind == "key"
    assert key_op("final").kind == "type"
