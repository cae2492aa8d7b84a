"""scripts/campaign.sh: every campaign's phases name nodes or groups its pipeline has, with its overrides.

A phase that names no node stops the runner the moment the phase before it is done (hours into a
campaign, with nobody watching), so the names are checked here, against the pipelines as they are.
"""

import re
from pathlib import Path

import pytest

from synth.pipeline.runner import load_pipeline

SCRIPT = Path(__file__).parents[2] / "scripts" / "campaign.sh"


def campaigns() -> dict[str, tuple[str, list[str], list[list[str]]]]:
    """name -> (pipeline, --set overrides, phases) read from the script's ``case`` block."""
    text = SCRIPT.read_text()
    block = text[text.index('case "$NAME" in'):text.index("esac")]
    out = {}
    for name, body in re.findall(r"^  (\w+)\)\n(.*?);;", block, re.M | re.S):
        pipeline = re.search(r"PIPELINE=([\w.-]+)", body).group(1)
        sets = re.findall(r"--set '([^']+)'", body)
        phases = re.search(r"PHASES=\((.*)\)", body, re.S).group(1)
        out[name] = (pipeline, sets, [p.split() for p in re.findall(r'"([^"]*)"', phases)])
    return out


def test_the_script_defines_both_campaigns():
    found = campaigns()
    assert set(found) == {"replication", "routing"}
    assert all(phases and all(phases) for _, _, phases in found.values())


@pytest.mark.parametrize("name", ["replication", "routing"])
def test_every_phase_names_nodes_of_its_pipeline(name, tmp_path):
    pipeline, sets, phases = campaigns()[name]
    pipe = load_pipeline(pipeline, sets, root=str(tmp_path))
    for phase in phases:
        assert pipe.targets(phase), phase  # raises ConfigError on a name the pipeline lacks
