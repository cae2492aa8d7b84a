"""A BrowserEnv route run checkpointed every few updates (not after each: the K=6 pixel graph's checkpoint,
nets and Adam moments, is ~95 MB) still resumes: a run killed between checkpoints goes on from the last one."""

import logging

import pandas as pd
import pytest

from synth.ppo.trainer import GraphPPO
from synth.pipeline.registry import StageContext, get_stage
from synth.routing.config import RouteConfig


@pytest.mark.slow
@pytest.mark.browser
def test_a_route_run_killed_between_checkpoints_resumes_from_the_last_one(tmp_path, monkeypatch, caplog):
    cfg = RouteConfig(method="hard", env_id="synth/BrowserEnv-Form-L0-Frames-v0", architecture="nature", k=2,
                      total_timesteps=4 * 8, n_envs=1, n_steps=8, batch_size=8, n_epochs=1, eval_episodes=0,
                      checkpoint_every=2, seed=3)
    ckpt = tmp_path / ".ckpt" / "state.pt"
    real_update, calls = GraphPPO.update, []

    def update(self, buf):  # dies in its third update, after the checkpoint of update 2
        calls.append(len(calls) + 1)
        if len(calls) == 3:
            assert ckpt.is_file()
            raise KeyboardInterrupt("killed")
        return real_update(self, buf)

    monkeypatch.setattr(GraphPPO, "update", update)

    def run():
        return get_stage("route").fn(StageContext(config=cfg, inputs={}, out=tmp_path, node="r", key="k"))

    with pytest.raises(KeyboardInterrupt):
        run()
    written = ckpt.stat().st_mtime_ns
    monkeypatch.setattr(GraphPPO, "update", real_update)
    with caplog.at_level(logging.INFO, logger="synth"):
        m = run()
    assert "resumed at update 2 (16 steps)" in caplog.text  # update 3, lost with the kill, is redone
    assert (m["updates"], m["steps"]) == (4, 32) and m["expert_fp_per_step"] == 1.0
    assert list(pd.read_csv(tmp_path / "curve.csv")["update"]) == [2, 4]  # a curve row with each checkpoint
    assert ckpt.stat().st_mtime_ns > written  # and update 4's checkpoint was written
