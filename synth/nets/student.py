"""The student artifact every stage after distillation reads and writes.

A student run holds ``student.pt`` (state dicts: ``router`` and ``s0..s{K-1}``, loaded with
``weights_only=True``) and ``student.json`` (kind, K, H, architecture, widths, shapes).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from synth.artifacts import load_json, load_state_dict, save_json, save_state_dict
from synth.nets.policy import PolicyNet, RouterNet
from synth.errors import ArtifactError

if TYPE_CHECKING:
    from synth.pipeline.store import Run

STUDENT_FILE, STUDENT_META = "student.pt", "student.json"


def save_student(out: Path, router: RouterNet | None, specialists: list[PolicyNet], meta: dict) -> None:
    """Write a student (graph or monolithic) as state dicts plus its description."""
    state = {f"s{i}": net.state_dict() for i, net in enumerate(specialists)}
    if router is not None:
        state["router"] = router.state_dict()
    save_state_dict(out / STUDENT_FILE, state)
    save_json(out / STUDENT_META, meta)


def load_student(run: Run) -> tuple[RouterNet | None, list[PolicyNet], dict]:
    """Rebuild the networks of a student run (any stage that wrote ``student.pt``)."""
    meta = load_json(run.file(STUDENT_META))
    state = load_state_dict(run.file(STUDENT_FILE))
    obs_shape, n_actions, arch = tuple(meta["obs_shape"]), meta["n_actions"], meta["architecture"]
    try:
        specialists = []
        for i in range(meta["k"]):
            net = PolicyNet(arch, obs_shape, n_actions, meta.get("width", 1.0))
            net.load_state_dict(state[f"s{i}"])
            specialists.append(net)
        router = None
        if meta["kind"] == "graph":
            router = RouterNet(arch, obs_shape, meta["k"], meta.get("router_hidden", 64),
                               shared_encoder=meta.get("router_encoder", "own") == "shared")
            router.load_state_dict(state["router"])
    except (KeyError, RuntimeError) as exc:
        raise ArtifactError(f"cannot rebuild the student of {run.path}: {exc}") from exc
    return router, specialists, meta
