"""Training a teacher: PPO through its curriculum, with periodic validation, best-checkpoint
selection and checkpoints a killed run resumes from, to the same bytes as a run never killed.

A checkpoint (written at each validation, at the start of a rollout) is ``.ckpt/last-<t>.zip`` (the
model), ``.ckpt/resume-<t>.pt`` (what the next rollout depends on besides the model: the RNG states
of torch, numpy and Python, every sub-env's episode in progress as its seed and actions
(:class:`~synth.teacher.vec_env.EpisodeReplay`), SB3's last observations, episode-start flags and
episode-info buffer) and ``.ckpt/best-<t>.zip``, all named by ``state.json``, which is written last:
a kill at any point leaves the previous checkpoint whole.

The stage (:mod:`synth.teacher.stage`) only builds a :class:`TeacherTrainer` over its work
folder and writes what it returns.
"""

from __future__ import annotations

import io
import logging
import os
import random
import time
import zipfile
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.utils import explained_variance, obs_as_tensor
from stable_baselines3.common.vec_env import DummyVecEnv

from synth import numerics
from synth.artifacts import load_json, load_state_dict, save_json, save_state_dict
from synth.envs.families import env_family
from synth.envs.minigrid import resolve_env_id
from synth.teacher.config import TeacherConfig
from synth.teacher.core import VALIDATION_SEED, PaperCNN, evaluate, policy_kwargs
from synth.envs.replay import EpisodeReplay, episode_states, restore_episodes
from synth.teacher.vec_env import ForkedVecEnv, step_one

log = logging.getLogger(__name__)

#: Columns of ``curve.csv``. The checkpoint state's rows also hold ``wall_s`` (training seconds so far):
#: a wall clock is not the key's content, so it goes to the manifest's metrics, not to an artifact.
CURVE_COLUMNS = ["timesteps", "phase_env", "val_success", "val_return", "train_return"]
#: Attributes SB3 would save that belong to the session, not the model: the wall clock at ``learn``,
#: the run folder's path, and episode infos with wall-clock times. Left out, the same model saves to
#: the same bytes.
SESSION_ATTRIBUTES = ["start_time", "tensorboard_log", "ep_info_buffer", "ep_success_buffer"]


def vec_env(cfg: TeacherConfig, env_id: str, seed: int):
    """The teacher's vectorised training env for one curriculum phase: SB3's ``SubprocVecEnv``, a
    :class:`ForkedVecEnv` (``env_workers`` 1) or SB3's ``DummyVecEnv``."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    cls = SubprocVecEnv if cfg.vec_env == "subproc" else ForkedVecEnv if cfg.workers() else DummyVecEnv
    maker = env_family(env_id).maker  # MiniGrid: make_teacher_env; gymnasium's envs: gym.make with T_max
    return make_vec_env(maker, n_envs=cfg.n_envs, seed=seed, vec_env_cls=cls,
                        env_kwargs={"env_id": env_id, "t_max": cfg.t_max}, wrapper_class=EpisodeReplay)


class ChannelsFirstRolloutBuffer(RolloutBuffer):
    """SB3's rollout buffer whose minibatch observations ``(N, H, W, C)`` are laid out channels-first
    in memory: the same tensor, strided so that :class:`PaperCNN`'s permute to ``(N, C, H, W)`` is
    contiguous."""

    def _get_samples(self, batch_inds, env=None):
        samples = super()._get_samples(batch_inds, env)
        obs = samples.observations
        return samples._replace(observations=obs.permute(0, 3, 1, 2).contiguous().permute(0, 2, 3, 1))


class TeacherPPO(PPO):
    """SB3's PPO with a lean rollout collection: the same samples, parameters and logs as SB3's PPO at
    a seed with oneDNN off while it collects (tests/teacher/test_teacher_ppo.py), at less cost per vector step.

    * oneDNN off while collecting: the policy is forwarded on one row per env (8 by default), where
      oneDNN's set-up costs more than the convolution itself (8 rows, loaded 2-core machine: 11.1 ms
      per forward with it, 5.2 ms without). The minibatch updates keep it. A convolution is then
      ATen's im2col and an MKL GEMM, which under MKL's COMPATIBLE branch (the default profile's,
      synth/numerics.py) rounds otherwise than oneDNN's kernel: plain SB3 collects other values.
    * For a categorical policy (the teacher's), :meth:`_collect_lean` replaces SB3's per-step
      ``policy(obs)``: features, logits and value by the policy's own modules, the action drawn by
      the same ``torch.multinomial`` call on the same probabilities that SB3's ``Categorical``
      distribution makes, without building the distribution objects; the paper's CNN and the linear
      heads as their layers' functional ops, an empty ``mlp_extractor`` skipped (the same arithmetic
      without the module calls). Any other policy (a Gaussian
      one, gSDE, separate extractors) runs SB3's loop unchanged.
    * A plain DummyVecEnv is stepped by :func:`_vec_step`: SB3's ``step_wait`` without the deep copy
      of the info dicts.
    * Adam's fused step in the updates (:func:`synth.teacher.core.policy_kwargs` asks SB3 for it, and
      :meth:`_fuse_adam` switches a loaded model's optimizer to it): its CPU kernel takes the exact
      vector square root, where the per-tensor and ``foreach`` steps go through MKL's VML, which rounds
      otherwise on AMD than on Intel CPUs (synth/numerics.py). Bit-identical to SB3's PPO built with
      the same ``policy_kwargs`` (tested).
    * ``channels_first=True`` (off by default; the paper's CNN only): update minibatches laid out
      channels-first in memory (:class:`ChannelsFirstRolloutBuffer`), so that the CNN's permute is
      contiguous and oneDNN's convolutions run faster (256 rows, forward + backward: 8.4 -> 6.5 ms on
      the loaded 2-core machine). The same arithmetic up to float rounding, so no longer
      bit-identical to SB3's PPO: a 40k-step quick-pipeline teacher then follows another trajectory
      (validation 0.05/0.05/0.20/0.05/0.10 instead of 0.05/0.05/0.25/0.15/0.35), hence off by
      default, where TeacherPPO trains exactly as SB3's PPO does.
    """

    def __init__(self, *args, channels_first: bool = False, **kwargs):
        self.channels_first = channels_first
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        if (getattr(self, "channels_first", False) and self.rollout_buffer_class is None
                and self.policy_kwargs.get("features_extractor_class") is PaperCNN):
            self.rollout_buffer_class = ChannelsFirstRolloutBuffer
        super()._setup_model()
        ex = self.policy.mlp_extractor  # the teacher's net_arch=[]: the identity, skipped by _heads
        self._identity_extractor = all(isinstance(m, torch.nn.Sequential) and len(m) == 0
                                       for m in (ex.policy_net, ex.value_net))

    def _fuse_adam(self) -> None:
        """Every Adam group on the fused step, before each update (a loaded zip's or checkpoint's groups
        come with their own settings)."""
        optimizer = self.policy.optimizer
        if isinstance(optimizer, torch.optim.Adam):
            for group in optimizer.param_groups:
                group.update(foreach=False, **numerics.ADAM_STEP)

    def _features(self, obs: torch.Tensor) -> torch.Tensor:
        """``policy.extract_features(obs)``; for :class:`PaperCNN` its forward's functional ops."""
        policy = self.policy
        fe = policy.features_extractor
        if type(fe) is not PaperCNN:
            return policy.extract_features(obs)
        x = preprocess_obs(obs, policy.observation_space, normalize_images=policy.normalize_images)
        conv1, conv2, fc = fe.conv[0], fe.conv[2], fe.fc[0]
        h = F.relu(conv1._conv_forward(x.permute(0, 3, 1, 2), conv1.weight, conv1.bias))
        h = F.relu(conv2._conv_forward(h, conv2.weight, conv2.bias)).flatten(1)
        return F.relu(F.linear(h, fc.weight, fc.bias))

    def _heads(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(action logits, values)``: ``mlp_extractor`` then ``action_net`` and ``value_net``, with an
        empty extractor (the teacher's ``net_arch=[]``: the identity) skipped and linear heads called as
        ``F.linear`` (the same ops without the module calls)."""
        policy = self.policy
        latent_pi, latent_vf = (features, features) if self._identity_extractor else policy.mlp_extractor(features)
        return _linear(policy.action_net, latent_pi), _linear(policy.value_net, latent_vf)

    def _evaluate_actions(self, obs: torch.Tensor, actions: torch.Tensor):
        """``policy.evaluate_actions(obs, actions)`` for a categorical policy: (values, log-probs,
        entropies) by the same ops as SB3's ``Categorical`` distribution (normalised logits; log-prob by
        ``gather``; entropy from the logits clamped at the dtype's minimum times their softmax), without
        building the distribution object or validating its arguments (bit-identical values and
        gradients, tested)."""
        logits, values = self._heads(self._features(obs))
        logits = logits - logits.logsumexp(dim=-1, keepdim=True)
        index, log_pmf = torch.broadcast_tensors(actions.long().unsqueeze(-1), logits)
        log_prob = log_pmf.gather(-1, index[..., :1]).squeeze(-1)
        clamped = torch.clamp(logits, min=torch.finfo(logits.dtype).min)
        entropy = -(clamped * F.softmax(logits, dim=-1)).sum(-1)
        return values, log_prob, entropy

    def train(self) -> None:
        """SB3's ``PPO.train``, minibatch for minibatch (the same losses, clipping, early stop on
        ``target_kl``, logged scalars), with :meth:`_evaluate_actions` for a categorical policy. Any
        other policy trains by SB3's own ``train``."""
        self._fuse_adam()
        if not self._lean_applies():
            return super().train()
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        clip_range_vf = None if self.clip_range_vf is None else self.clip_range_vf(self._current_progress_remaining)
        logged: dict[str, list] = {"entropy_loss": [], "policy_gradient_loss": [], "value_loss": [],
                                   "clip_fraction": []}
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for data in self.rollout_buffer.get(self.batch_size):
                values, log_prob, entropy = self._evaluate_actions(data.observations, data.actions.long().flatten())
                values = values.flatten()
                advantages = data.advantages
                if self.normalize_advantage and len(advantages) > 1:  # SB3 #325: not for a batch of one
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                ratio = torch.exp(log_prob - data.old_log_prob)
                policy_loss = -torch.min(advantages * ratio,
                                         advantages * torch.clamp(ratio, 1 - clip_range, 1 + clip_range)).mean()
                logged["policy_gradient_loss"].append(policy_loss.item())
                logged["clip_fraction"].append(torch.mean((torch.abs(ratio - 1) > clip_range).float()).item())
                values_pred = values if clip_range_vf is None else data.old_values + torch.clamp(
                    values - data.old_values, -clip_range_vf, clip_range_vf)
                value_loss = F.mse_loss(data.returns, values_pred)
                logged["value_loss"].append(value_loss.item())
                entropy_loss = -torch.mean(entropy)
                logged["entropy_loss"].append(entropy_loss.item())
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                with torch.no_grad():  # the approximate reverse KL of SB3 #417
                    log_ratio = log_prob - data.old_log_prob
                    approx_kl_div = torch.mean((torch.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break
        buffer = self.rollout_buffer
        for name, values_logged in logged.items():
            self.logger.record(f"train/{name}", np.mean(values_logged))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance",
                           explained_variance(buffer.values.flatten(), buffer.returns.flatten()))
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps):
        previous = torch.backends.mkldnn.enabled
        torch.backends.mkldnn.enabled = False
        try:
            if self._lean_applies():
                return self._collect_lean(env, callback, rollout_buffer, n_rollout_steps)
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        finally:
            torch.backends.mkldnn.enabled = previous

    def _lean_applies(self) -> bool:
        from stable_baselines3.common.distributions import CategoricalDistribution

        return (isinstance(self.action_space, spaces.Discrete) and not self.use_sde
                and isinstance(self.policy.action_dist, CategoricalDistribution)
                and self.policy.share_features_extractor)

    def _collect_lean(self, env, callback, rollout_buffer, n_rollout_steps) -> bool:
        """SB3's ``OnPolicyAlgorithm.collect_rollouts`` for a categorical policy, step for step (the
        callbacks see the same locals), with the policy's forward and sampling written out."""
        assert self._last_obs is not None, "No previous observation was provided"
        policy = self.policy
        policy.set_training_mode(False)
        n_steps = 0
        rollout_buffer.reset()
        callback.on_rollout_start()
        while n_steps < n_rollout_steps:
            with torch.inference_mode():  # no_grad's values, without autograd's version counters
                obs_tensor = obs_as_tensor(self._last_obs, self.device)
                logits, values = self._heads(self._features(obs_tensor))
                # torch.distributions.Categorical(logits=...): normalised logits, probs = their
                # softmax, sample = multinomial(probs, 1, replacement), log_prob = gather
                logits = logits - logits.logsumexp(dim=-1, keepdim=True)
                actions = torch.multinomial(torch.softmax(logits, dim=-1), 1, True)
                log_probs = logits.gather(-1, actions).squeeze(-1)
            actions = actions.numpy().reshape(-1)
            clipped_actions = actions
            new_obs, rewards, dones, infos = _vec_step(env, clipped_actions)
            self.num_timesteps += env.num_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            actions = actions.reshape(-1, 1)
            for idx, done in enumerate(dones):  # timeouts bootstrap with the value function (SB3 #633)
                if (done and infos[idx].get("terminal_observation") is not None
                        and infos[idx].get("TimeLimit.truncated", False)):
                    terminal_obs = policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                    with torch.no_grad():
                        terminal_value = policy.predict_values(terminal_obs)[0]
                    rewards[idx] += self.gamma * terminal_value
            rollout_buffer.add(self._last_obs, actions, rewards, self._last_episode_starts, values, log_probs)
            self._last_obs = new_obs
            self._last_episode_starts = dones
        with torch.no_grad():
            values = policy.predict_values(obs_as_tensor(new_obs, self.device))
        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True


def _linear(net: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``net(x)``; for a plain ``nn.Linear`` its ``F.linear`` (the same op without the module call)."""
    return F.linear(x, net.weight, net.bias) if type(net) is torch.nn.Linear else net(x)


def _vec_step(env, actions: np.ndarray):
    """``env.step(actions)``; for a plain :class:`DummyVecEnv` its ``step_wait`` (:func:`step_one` for
    each sub-env) with the info dicts returned in a new list instead of deep-copied (the copy is ~40 us
    of a vector step's ~1 ms). The same values: each sub-env's step returns a new info dict, and the
    collection reads the dicts before the next step (its bootstrapping, the episode buffer, the
    callbacks' ``infos``). A :class:`ForkedVecEnv` returns them so by itself."""
    if type(env) is not DummyVecEnv:
        return env.step(actions)
    env.step_async(actions)
    for i in range(env.num_envs):
        step_one(env, i, env.actions[i])
    return env._obs_from_buf(), np.copy(env.buf_rews), np.copy(env.buf_dones), list(env.buf_infos)


def new_model(cfg: TeacherConfig, env, tensorboard_log: str | None = None):
    """A fresh :class:`TeacherPPO` with the config's hyperparameters."""
    return TeacherPPO("MlpPolicy", env, learning_rate=cfg.learning_rate, n_steps=cfg.n_steps,
               batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, gamma=cfg.gamma,
               gae_lambda=cfg.gae_lambda, clip_range=cfg.clip_range, ent_coef=cfg.ent_coef,
               vf_coef=cfg.vf_coef, max_grad_norm=cfg.max_grad_norm,
               policy_kwargs=policy_kwargs(cfg.architecture), seed=cfg.seed, device="cpu", verbose=0,
               tensorboard_log=tensorboard_log)


def save_atomic(model, path: Path) -> None:
    """``model.save`` in SB3's format, byte for byte the same for the same model, to a temporary name
    then renamed (a kill never leaves half a zip). Without :data:`SESSION_ATTRIBUTES`, the zip's
    entries dated 1980 (SB3 dates some with the clock), without SB3's ``system_info.txt`` (the
    kernel build, which SB3's loading does not read; the manifest records the system), and each
    pickled value of ``data`` without the readable description SB3 writes beside it (``repr`` of
    functions, with this process's memory addresses; loading reads only ``:serialized:``)."""
    raw = io.BytesIO()
    model.save(raw, exclude=SESSION_ATTRIBUTES)
    raw.seek(0)
    tmp = path.with_name(path.stem + ".tmp.zip")
    with zipfile.ZipFile(raw) as src, zipfile.ZipFile(tmp, "w") as dst:
        for info in src.infolist():
            if info.filename == "system_info.txt":
                continue
            entry = zipfile.ZipInfo(info.filename, date_time=(1980, 1, 1, 0, 0, 0))
            entry.compress_type, entry.external_attr = info.compress_type, info.external_attr
            content = src.read(info)
            if info.filename == "data":
                content = _without_descriptions(content)
            dst.writestr(entry, content)
    os.replace(tmp, path)


def _without_descriptions(data: bytes) -> bytes:
    """SB3's ``data`` JSON with every pickled value reduced to its ``:type:`` and ``:serialized:``."""
    import json

    values = json.loads(data)
    for name, value in values.items():
        if isinstance(value, dict) and ":serialized:" in value:
            values[name] = {key: value[key] for key in (":type:", ":serialized:") if key in value}
    return json.dumps(values, indent=4).encode()


def resume_state(model) -> dict:
    """What the next rollout depends on besides the model's own save (see the module docstring), as a
    state dict that loads with ``weights_only=True``. ``envs`` is None where the sub-envs cannot be
    replayed (a resumed run then starts new episodes, as before exact resumes)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    obs = model._last_obs
    envs = episode_states(model.env) if isinstance(obs, np.ndarray) else None
    return {
        "timesteps": int(model.num_timesteps), "envs": envs,
        "last_obs": torch.from_numpy(obs.copy()) if envs is not None else None,
        "episode_starts": torch.from_numpy(np.asarray(model._last_episode_starts, bool).copy()) if envs is not None else None,
        "ep_info_buffer": list(model.ep_info_buffer or ()), "ep_success_buffer": list(model.ep_success_buffer or ()),
        "torch_rng": torch.get_rng_state(), "numpy_rng": [kind, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, gauss],
        "python_rng": random.getstate(),
    }


def restore_resume_state(model, state: dict) -> None:
    """Put ``state`` (from :func:`resume_state`) back into ``model`` and its env: the episodes rebuilt in
    the process holding each sub-env, then the RNG states (last: loading the model reseeds them)."""
    if state["envs"] is not None:
        last_obs = state["last_obs"].numpy()
        restore_episodes(model.env, state["envs"], last_obs)
        model._last_obs, model._last_episode_starts = last_obs, state["episode_starts"].numpy()
    model.ep_info_buffer = deque(state["ep_info_buffer"], maxlen=model._stats_window_size)
    model.ep_success_buffer = deque(state["ep_success_buffer"], maxlen=model._stats_window_size)
    torch.set_rng_state(state["torch_rng"])
    kind, keys, pos, has_gauss, gauss = state["numpy_rng"]
    np.random.set_state((kind, keys.numpy().astype(np.uint32), pos, has_gauss, gauss))
    version, internal, gauss_next = state["python_rng"]
    random.setstate((version, tuple(internal), gauss_next))


class ValidationCallback(BaseCallback):
    """Validates and checkpoints at the start of a rollout once ``validate_every`` steps have
    passed, collects finished episodes' returns and advances the trainer's progress bar."""

    def __init__(self, trainer: TeacherTrainer, phase: str):
        super().__init__()
        self.trainer, self.phase = trainer, phase

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps >= self.trainer.state["next_validation"]:
            self.trainer.validate_and_checkpoint(self.model, self.phase)

    def _on_step(self) -> bool:
        if self.trainer.stopped:
            return False
        for info in self.locals.get("infos", ()):
            if "episode" in info:
                self.trainer.recent_returns.append(float(info["episode"]["r"]))
        if self.trainer.bar is not None:
            self.trainer.bar.update(self.training_env.num_envs)
        return True


class TeacherTrainer:
    """PPO through the curriculum with validation and checkpoints in ``ckpt``.

    Args:
        cfg: The teacher config.
        ckpt: Checkpoint folder (``state.json`` naming ``last-<t>.zip``, ``resume-<t>.pt`` and
            ``best-<t>.zip``); a run that finds a checkpoint there resumes from it.
        progress: ``progress(total=, desc=, unit=)`` returning a tqdm-like bar, or None.
        tensorboard_log: Folder for SB3's TensorBoard event files, or None.
    """

    def __init__(self, cfg: TeacherConfig, ckpt: Path, progress: Callable | None = None,
                 tensorboard_log: str | None = None):
        self.cfg, self.ckpt, self.progress, self.tensorboard_log = cfg, ckpt, progress, tensorboard_log
        self.ckpt.mkdir(parents=True, exist_ok=True)
        state_path = self.ckpt / "state.json"
        self.state = load_json(state_path) if state_path.is_file() else {
            "next_validation": 0, "best": None, "curve": [], "train_seconds": 0.0,
            "resumes": 0, "last": None,
        }
        self.recent_returns: list[float] = []
        self.bar = None
        self._t0 = time.time()

    @property
    def stopped(self) -> bool:
        """The stopping rule (``stop_at_success``) has fired: training ends at this checkpoint."""
        return self.state.get("stopped") is not None

    @property
    def resuming(self) -> bool:
        return self.state.get("last") is not None

    @property
    def best_path(self) -> Path:
        """The best checkpoint so far (the frozen teacher once training ends)."""
        return self.ckpt / f"best-{self.state['best']['timesteps']}.zip"

    def _last_paths(self) -> tuple[Path, Path]:
        t = self.state["last"]
        return self.ckpt / f"last-{t}.zip", self.ckpt / f"resume-{t}.pt"

    def validate_and_checkpoint(self, model, phase: str) -> None:
        """Evaluate on the target env, keep the best checkpoint, write the last one and the state."""
        cfg = self.cfg
        t = int(model.num_timesteps)
        val = evaluate(model.policy, cfg.env_id, cfg.t_max, cfg.validate_episodes, cfg.reference_mode,
                       seed=VALIDATION_SEED + cfg.seed)
        elapsed = self.state["train_seconds"] + time.time() - self._t0
        row = {"timesteps": t, "phase_env": phase, "val_success": val.success_rate,
               "val_return": float(val.episode_return.mean()),
               "train_return": float(np.mean(self.recent_returns)) if self.recent_returns else None,
               "wall_s": round(elapsed, 1)}
        self.state["curve"].append(row)
        self.recent_returns = []
        logger = getattr(model, "_logger", None)  # set once learn() has begun
        if logger is not None:  # written with SB3's next dump, beside its rollout/ and train/ scalars
            logger.record("validation/success", row["val_success"])
            logger.record("validation/return", row["val_return"])
        score = [val.success_rate, row["val_return"]]
        if (cfg.stop_at_success is not None and phase == resolve_env_id(cfg.env_id)
                and val.success_rate >= cfg.stop_at_success):
            self.state["stopped"] = {"timesteps": t, "val_success": val.success_rate}
            self.state["best"] = {"score": score, "timesteps": t}  # the stopping rule freezes this checkpoint
            save_atomic(model, self.best_path)
        elif self.state["best"] is None or score > self.state["best"]["score"]:
            self.state["best"] = {"score": score, "timesteps": t}
            save_atomic(model, self.best_path)
        # every file of this checkpoint first, under its own names; state.json, which names them, last
        save_atomic(model, self.ckpt / f"last-{t}.zip")
        save_state_dict(self.ckpt / f"resume-{t}.pt", resume_state(model))
        self.state["last"] = t
        self.state["next_validation"] = t + cfg.validate_every
        self.state["train_seconds"] = elapsed
        self._t0 = time.time()
        save_json(self.ckpt / "state.json.tmp", self.state)
        os.replace(self.ckpt / "state.json.tmp", self.ckpt / "state.json")
        keep = {self.best_path.name, *(p.name for p in self._last_paths()), "state.json"}
        for path in self.ckpt.iterdir():
            if path.name not in keep:
                path.unlink(missing_ok=True)
        log.info("teacher: %d steps (%s) validation success %.2f return %.3f", t, phase,
                 val.success_rate, row["val_return"])

    def _resumed_model(self, env):
        """The model of the last checkpoint with the state its next rollout depends on (``env``: the
        vector env of the checkpoint's phase, its episodes rebuilt; None: the model alone)."""
        last, resume = self._last_paths()
        model = TeacherPPO.load(last, env=env, device="cpu", tensorboard_log=self.tensorboard_log)
        if env is not None:
            restore_resume_state(model, load_state_dict(resume))
        if self.bar is not None:
            self.bar.update(int(model.num_timesteps))
        return model

    def train(self):
        """Train through every curriculum phase (resuming if a checkpoint exists); return the last model."""
        cfg = self.cfg
        model = env = None
        resumed_at = self.state["last"] if self.resuming else None
        if resumed_at is not None:
            self.state["resumes"] += 1
            log.info("teacher: resuming from checkpoint at %d steps", resumed_at)
        if self.progress is not None:
            self.bar = self.progress(total=cfg.total_timesteps, desc="teacher", unit="step")
        for index, (phase, end) in enumerate(zip(cfg.curriculum, cfg.phase_ends)):
            if self.stopped:
                break
            # a phase ends once a rollout reaches its end; the checkpoint lies in the first phase it does not
            done_at = model.num_timesteps if model is not None else resumed_at
            if done_at is not None and done_at >= end:
                continue
            if env is not None:
                env.close()
            env = vec_env(cfg, phase.env_id, cfg.seed + 1000 * index)
            if model is not None:
                model.set_env(env)
            elif resumed_at is None:
                model = new_model(cfg, env, self.tensorboard_log)
            else:
                model = self._resumed_model(env)
                if model._last_obs is None:  # envs that cannot be replayed: new episodes, other seeds
                    env.seed(cfg.seed + 1000 * index + 100_000 * self.state["resumes"])
            if model.num_timesteps < end:
                model.learn(end - model.num_timesteps, callback=ValidationCallback(self, resolve_env_id(phase.env_id)),
                            reset_num_timesteps=False, tb_log_name="teacher")
        if model is None:  # the checkpoint was the last one (the stopping rule's, or the final validation)
            model = self._resumed_model(None)
        if not self.stopped and (not self.state["curve"] or self.state["curve"][-1]["timesteps"] < model.num_timesteps):
            self.validate_and_checkpoint(model, resolve_env_id(cfg.curriculum[-1].env_id))
        if env is not None:  # closed after the last checkpoint, which reads its episodes
            env.close()
        if self.bar is not None:
            self.bar.close()
        return model
