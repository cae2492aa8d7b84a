"""numbers.json beside every report, and `synth report --compare REF`: equal, different, missing reference."""

import json

import pytest

from synth.errors import ConfigError
from synth.report.compare import NUMBERS_FILE, compare, read_numbers, table_numbers
from synth.report.core import build_report, default_out

pytestmark = pytest.mark.slow


def test_table_numbers_by_hand():
    md = ["## Teacher", "", "| env | mode | success (%) | key |", "|---|---|---|---|",
          "| E | greedy | 10.0 | `k` |", "| E | sampled | 44.0 | `k` |", "",
          "### Time to a validation success", "", "| node | >= 50% |", "|---|---|", "| t | 10,240 / 0.3 min |",
          "## Provenance", "", "| stage | key | duration (s) |", "|---|---|---|", "| teacher | `k` | 15.7 |"]
    assert table_numbers(md) == {"Teacher | E | success (%)": "10.0", "Teacher | E #2 | success (%)": "44.0",
                                 "Time to a validation success | t | >= 50%": "10,240"}


def test_the_report_writes_its_numbers_and_the_default_place_is_under_the_runs_root(tiny_runs):
    pipe, runs = tiny_runs
    path = build_report(pipe)
    assert path == pipe.store.root / "reports" / "tiny" / "REPORT.md" and path.parent.parent == default_out(pipe)
    numbers = read_numbers(path.parent)
    assert numbers["keys"] == {n: r.key for n, r in runs.items()}
    ev = runs["evaluate"].metrics
    assert numbers["numbers"]["Evaluation (Table 5.4 analogue) | evaluate | SR (%) ↑"] == f"{ev['success_pct']:.1f}"
    assert numbers["numbers"]["Summary | evaluate | success (%)"] == f"{ev['success_pct']:.1f}"
    assert not any(k.startswith("Provenance") or k.endswith("| key") for k in numbers["numbers"])


def test_compare_equal_different_and_missing(tiny_runs, tmp_path):
    pipe, _ = tiny_runs
    reference = build_report(pipe, tmp_path / "ref").parent
    again = build_report(pipe, tmp_path / "again").parent
    result = compare(read_numbers(again), read_numbers(reference), "ref/tiny")
    n = len(read_numbers(reference)["numbers"])
    assert result.reproduced and n > 20
    assert result.line() == (f"reproduced: all {n} numbers equal the committed reference (ref/tiny); "
                             f"run keys: all {len(pipe.nodes)} equal the reference's")
    changed = json.loads((reference / NUMBERS_FILE).read_text())
    name = "Evaluation (Table 5.4 analogue) | evaluate | return ↑"
    mine = changed["numbers"][name]
    changed["numbers"][name] = "9.999"
    changed["keys"]["evaluate"] = "0" * 64
    result = compare(read_numbers(again), changed, "ref/tiny")
    assert not result.reproduced
    assert result.line() == (f"differs: 1 of {n} numbers differ from the committed reference (ref/tiny): "
                             f"{name}: {mine} here, 9.999 in the reference; run keys: 1 of {len(pipe.nodes)} differ "
                             "from the reference's (another config, code or numerics profile)")
    with pytest.raises(ConfigError, match=r"no reference to compare with: .*nowhere/numbers.json does not exist"):
        read_numbers(tmp_path / "nowhere")
    (reference / NUMBERS_FILE).unlink()
    with pytest.raises(ConfigError, match="written before reports carried their numbers"):
        read_numbers(reference)


def test_numbers_that_differ_on_another_vendors_cpu_name_the_cause():
    """A reference made on an AMD CPU and numbers made on an Intel one: the line names both and what it means;
    two Intel machines (or an unrecorded reference) add nothing."""
    amd, intel = ["AuthenticAMD: AMD EPYC 7B13"], ["GenuineIntel: Intel(R) Xeon(R) Processor @ 2.60GHz"]
    mine = {"numbers": {"t | a | SR": "14.0"}, "keys": {"teacher": "k"}, "machines": intel}
    line = compare(mine, {"numbers": {"t | a | SR": "12.0"}, "keys": {"teacher": "k"}, "machines": amd}, "ref").line()
    assert line.endswith("; the reference ran on AuthenticAMD: AMD EPYC 7B13 and this report on GenuineIntel: "
                         "Intel(R) Xeon(R) Processor @ 2.60GHz: under the same keys the numerics profile should "
                         "give the same bytes on both vendors' CPUs, so a difference there is a numerics bug "
                         "(README, Numerics; `synth inspect KEY` names what each run ran)")
    for theirs in (intel, []):
        line = compare(mine, {"numbers": {"t | a | SR": "12.0"}, "keys": {"teacher": "k"}, "machines": theirs},
                       "ref").line()
        assert line.endswith("run keys: all 1 equal the reference's")
