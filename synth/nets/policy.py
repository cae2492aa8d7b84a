"""Student networks: the teacher's backbone for specialists, a router, a wide monolithic student.

All take MiniGrid's egocentric ``(N, 7, 7, 3)`` uint8 codes unchanged (as the teacher does)
and return action logits; ``value`` gives the critic used by PPO fine-tuning.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn


class ConvEncoder(nn.Module):
    """conv ``c1`` 2x2 -> conv ``c2`` 2x2 -> fc ``hidden`` (ReLU each): the paper's CNN at width 1."""

    def __init__(self, obs_shape: tuple[int, int, int], hidden: int = 64, c1: int = 16, c2: int = 32):
        super().__init__()
        height, width, channels = obs_shape
        self.conv = nn.Sequential(nn.Conv2d(channels, c1, 2), nn.ReLU(), nn.Conv2d(c1, c2, 2), nn.ReLU(),
                                  nn.Flatten())
        self.fc = nn.Sequential(nn.Linear(c2 * (height - 2) * (width - 2), hidden), nn.ReLU())
        self.out_dim = hidden

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        # the layers' own functional ops, called directly: the same arithmetic as running the
        # Sequential modules, without their call overhead, which is half the time of a forward on
        # the few rows a fine-tuning step sees (tests/distill/test_distill_core.py pins equality)
        conv1, conv2, fc = self.conv[0], self.conv[2], self.fc[0]
        h = F.relu(F.conv2d(obs.float().permute(0, 3, 1, 2), conv1.weight, conv1.bias))
        h = F.relu(F.conv2d(h, conv2.weight, conv2.bias)).flatten(1)
        return F.relu(F.linear(h, fc.weight, fc.bias))


class MLPEncoder(nn.Module):
    """flatten -> fc ``hidden`` -> fc ``hidden`` (ReLU each): the memoryless MLP teacher's body."""

    def __init__(self, obs_shape: tuple[int, ...], hidden: int = 64):
        super().__init__()
        size = 1
        for d in obs_shape:
            size *= d
        self.net = nn.Sequential(nn.Flatten(), nn.Linear(size, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.out_dim = hidden

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs.float())


class NatureEncoder(nn.Module):
    """The chapter's CNN for pixel envs (Section 5.7): conv 32 8x8 s4 -> conv 64 4x4 s2 -> conv 64 3x3 s1
    -> linear 256 (ReLU each), on channel-first ``(C, H, W)`` frames in [0, 1] (stacked frames as channels)."""

    def __init__(self, obs_shape: tuple[int, int, int], hidden: int = 256, width: float = 1.0):
        super().__init__()
        c1, c2 = round(32 * width), round(64 * width)
        self.conv = nn.Sequential(nn.Conv2d(obs_shape[0], c1, 8, stride=4), nn.ReLU(),
                                  nn.Conv2d(c1, c2, 4, stride=2), nn.ReLU(),
                                  nn.Conv2d(c2, c2, 3, stride=1), nn.ReLU(), nn.Flatten())
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, *obs_shape)).shape[1]
        self.fc = nn.Sequential(nn.Linear(flat, round(hidden * width)), nn.ReLU())
        self.out_dim = round(hidden * width)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.fc(self.conv(obs.float()))


def make_encoder(architecture: str, obs_shape: tuple[int, ...], width: float = 1.0) -> nn.Module:
    """Encoder of the teacher's architecture; ``width`` scales every layer (monolithic student).

    ``nature`` is the chapter's pixel CNN (:class:`NatureEncoder`)."""
    if architecture == "nature":
        return NatureEncoder(obs_shape, width=width)
    if architecture == "cnn":
        return ConvEncoder(obs_shape, hidden=round(64 * width), c1=round(16 * width), c2=round(32 * width))
    if architecture == "mlp":
        return MLPEncoder(obs_shape, hidden=round(64 * width))
    raise ValueError(f"architecture: expected 'cnn', 'mlp' or 'nature', got {architecture!r}")


class PolicyNet(nn.Module):
    """Encoder + linear action head + linear value head (a specialist, or the monolithic student)."""

    def __init__(self, architecture: str, obs_shape: tuple[int, ...], n_actions: int, width: float = 1.0):
        super().__init__()
        self.encoder = make_encoder(architecture, obs_shape, width)
        self.pi = nn.Linear(self.encoder.out_dim, n_actions)
        self.v = nn.Linear(self.encoder.out_dim, 1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.pi(self.encoder(obs))

    def logits_and_value(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoder(obs)
        return F.linear(h, self.pi.weight, self.pi.bias), F.linear(h, self.v.weight, self.v.bias).squeeze(-1)


def stackable(nets: Sequence[nn.Module]) -> bool:
    """True when :func:`stacked_logits_and_values` can forward ``nets`` as one: :class:`PolicyNet` nets on
    :class:`ConvEncoder` (MiniGrid's CNN) with the same layer shapes. Not the pixel ``nature`` CNN: its
    8x8 and 4x4 kernels run slower grouped than one by one (1.1-1.3x forward and backward, 6 units)."""
    if not nets or any(type(net) is not PolicyNet or type(net.encoder) is not ConvEncoder for net in nets):
        return False
    shapes = {tuple(p.shape for p in net.parameters()) for net in nets}
    return len(shapes) == 1


def stacked_logits_and_values(nets: Sequence[PolicyNet], obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Every net's ``logits_and_value`` on every row, as one forward: ``((N, K, A) logits, (N, K) values)``.

    The K nets' convolutions run as one grouped convolution (the input repeated K times along the
    channels, group ``k`` with net ``k``'s kernels), their linear layers as batched matmuls over
    the stacked weights; gradients reach each net's own parameters (stacked per call). The same
    arithmetic as K separate forwards up to float summation order (tests/routing/test_route_forwards.py). The
    nets must be :func:`stackable`.
    """
    return _grouped(nets, obs.float().permute(0, 3, 1, 2).repeat(1, len(nets), 1, 1))


def stacked_own_rows(nets: Sequence[PolicyNet], obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Net ``k``'s ``logits_and_value`` on its own rows ``obs[k]``, every net in one forward: ``obs`` is
    ``(K, N, H, W, C)``, the result ``((K, N, A) logits, (K, N) values)``. The grouped convolution of
    :func:`stacked_logits_and_values`, with channel block ``k`` of row ``n`` holding ``obs[k, n]`` instead
    of one row repeated; the same arithmetic as K separate forwards up to float summation order."""
    return _unit_heads(_grouped_features([net.encoder for net in nets], _own_blocks(obs)), nets)


def stacked_own_rows_and_router(nets: Sequence[PolicyNet], router: RouterNet, obs: torch.Tensor
                                ) -> tuple[tuple[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]:
    """:func:`stacked_own_rows` of ``nets`` on ``obs[:K]`` and the router's ``logits_and_value`` on its
    rows ``obs[K]``, in one forward: the router's encoder joins the units' grouped convolutions and
    batched fully connected layer as block ``K``, its own heads follow. ``obs`` is ``(K + 1, N, H, W, C)``
    (``K >= 1``); the router must be :func:`stackable_router` with the nets. The same arithmetic as
    separate forwards up to float summation order."""
    k = len(nets)
    f = _grouped_features([*(net.encoder for net in nets), router.encoder], _own_blocks(obs))
    return _unit_heads(f[:k], nets), (router.head(f[k]), router.v(f[k]).squeeze(-1))


def stackable_router(router: nn.Module, nets: Sequence[nn.Module]) -> bool:
    """True when :func:`stacked_own_rows_and_router` can forward ``router`` with ``nets``: the nets are
    :func:`stackable`, the router is a :class:`RouterNet` on a trainable :class:`ConvEncoder` of the
    units' encoder's layer shapes."""
    if not stackable(nets) or type(router) is not RouterNet or type(router.encoder) is not ConvEncoder:
        return False
    shapes = lambda enc: [p.shape for p in enc.parameters()]  # noqa: E731
    return not router.shared_encoder and shapes(router.encoder) == shapes(nets[0].encoder)


def _own_blocks(obs: torch.Tensor) -> torch.Tensor:
    """``(K, N, H, W, C)`` rows as the grouped convolutions' ``(N, K * C, H, W)`` input (block ``k``: ``obs[k]``)."""
    k, n, height, width, channels = obs.shape
    return obs.float().permute(1, 0, 4, 2, 3).reshape(n, k * channels, height, width)


def _grouped(nets: Sequence[PolicyNet], h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The K nets on ``(N, K * C, H, W)`` input (channel block ``k`` for net ``k``): ``((N, K, A), (N, K))``."""
    logits, values = _unit_heads(_grouped_features([net.encoder for net in nets], h), nets)
    return logits.transpose(0, 1), values.transpose(0, 1)


def _unit_heads(f: torch.Tensor, nets: Sequence[PolicyNet]) -> tuple[torch.Tensor, torch.Tensor]:
    """Net ``k``'s policy and value heads on its features ``f[k]``: ``((K, N, A) logits, (K, N) values)``."""
    return _linear(f, [net.pi for net in nets]), _linear(f, [net.v for net in nets])[..., 0]


def _grouped_features(encoders: Sequence[ConvEncoder], h: torch.Tensor) -> torch.Tensor:
    """The K conv encoders on ``(N, K * C, H, W)`` input (channel block ``k`` for encoder ``k``): their
    features ``(K, N, hidden)``, the two 2x2 convolutions grouped, the fully connected layer batched."""
    k, n = len(encoders), len(h)
    for j in (0, 2):  # the two 2x2 convolutions
        weight = torch.cat([enc.conv[j].weight for enc in encoders])
        bias = torch.cat([enc.conv[j].bias for enc in encoders])
        h = F.relu(F.conv2d(h, weight, bias, groups=k))
    h = h.reshape(n, k, -1).transpose(0, 1)  # (K, N, features): encoder k's flattened (c, h, w)
    return F.relu(_linear(h, [enc.fc[0] for enc in encoders]))


def _linear(inputs: torch.Tensor, mods: Sequence[nn.Linear]) -> torch.Tensor:
    """``(K, N, in) -> (K, N, out)``: linear layer ``k`` on slice ``k``, as one batched matmul."""
    weight = torch.stack([m.weight for m in mods]).transpose(1, 2)
    return torch.baddbmm(torch.stack([m.bias for m in mods])[:, None], inputs, weight)


class RouterNet(nn.Module):
    """The router: a 2-layer MLP head over K specialists and a value head, on a conv encoder.

    ``shared_encoder=False``: the router trains an encoder of its own (the teacher's architecture).
    ``shared_encoder=True``: the chapter's "lightweight two-layer MLP operating on a shared
    convolutional encoder": the encoder is a frozen copy of the teacher's (:meth:`share_encoder`
    loads it), so the router's trainable parameters are its MLP and value head only; the frozen
    encoder's are counted by :func:`frozen_count` and stated beside every parameter match.
    """

    def __init__(self, architecture: str, obs_shape: tuple[int, ...], k: int, hidden: int = 64,
                 shared_encoder: bool = False):
        super().__init__()
        self.encoder = make_encoder(architecture, obs_shape)
        self.head = nn.Sequential(nn.Linear(self.encoder.out_dim, hidden), nn.ReLU(), nn.Linear(hidden, k))
        self.v = nn.Linear(self.encoder.out_dim, 1)
        self.shared_encoder = shared_encoder
        if shared_encoder:
            self.encoder.requires_grad_(False)

    def share_encoder(self, features_extractor: nn.Module) -> None:
        """Load the teacher's features extractor (SB3 ``PaperCNN`` / ``MemorylessMLP``: the same
        layer layout as :class:`ConvEncoder` / :class:`MLPEncoder`) into the frozen encoder."""
        if not self.shared_encoder:
            raise ValueError("share_encoder: this router was built with shared_encoder=False")
        self.encoder.load_state_dict(features_extractor.state_dict())
        self.encoder.requires_grad_(False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(obs))

    def logits_and_value(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoder(obs)
        return self.head(h), self.v(h).squeeze(-1)


def param_count(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def frozen_count(module: nn.Module) -> int:
    """Number of frozen parameters (a shared encoder's)."""
    return sum(p.numel() for p in module.parameters() if not p.requires_grad)


def router_size(architecture: str, obs_shape: tuple[int, ...], k: int, hidden: int, encoder: str) -> int:
    """Every parameter of a router (trainable and frozen): what ``match: pool_router`` adds to the pool."""
    net = RouterNet(architecture, obs_shape, k, hidden, shared_encoder=encoder == "shared")
    return param_count(net) + frozen_count(net)


def matched_width(architecture: str, obs_shape: tuple[int, ...], n_actions: int, target: int) -> float:
    """Width multiplier whose :class:`PolicyNet` has the parameter count closest to ``target``."""
    best, best_gap = 1.0, float("inf")
    lo, hi = 0.25, 64.0
    for _ in range(40):  # params grow monotonically with width: bisect, then check neighbours
        mid = (lo + hi) / 2
        if param_count(PolicyNet(architecture, obs_shape, n_actions, mid)) < target:
            lo = mid
        else:
            hi = mid
    for w in (lo, hi):
        gap = abs(param_count(PolicyNet(architecture, obs_shape, n_actions, w)) - target)
        if gap < best_gap:
            best, best_gap = w, gap
    return best
