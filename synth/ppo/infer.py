"""Collection-time forwards of the graph's conv nets in numpy: each row through its own unit's weights.

During collection a unit is forwarded on the handful of rows it acts in (2 on average at K=5,
8 envs), where torch's per-op dispatch (~15 ops, ~100 us per small forward on this CPU) costs far
more than the arithmetic. :class:`NumpyConvNets` holds float32 numpy copies of K nets of the
:class:`~synth.nets.policy.ConvEncoder` family (taken with :meth:`~NumpyConvNets.refresh` at the
start of each rollout) and forwards a batch of rows in which row ``i`` uses net ``units[i]``: the
2x2 convolutions as matmuls over patches, one matmul per acting net and layer on that net's rows
only. Exactly one net's weights touch each row, as in the per-unit torch forward (the compute
claim of hard routing), and the same float32 arithmetic up to summation order (logits within
~1e-6 of torch's, checked in tests/ppo/test_infer.py).

Nets of another architecture (MLP, the pixel ``nature`` CNN) are not supported
(:meth:`NumpyConvNets.supports` is False) and keep the torch forward, as do nets watched by
forward hooks (:meth:`NumpyConvNets.hooked`: a forward-pass counter must see the rows).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from torch import nn

from synth.nets.policy import ConvEncoder


def _patches(x: np.ndarray) -> np.ndarray:
    """``(N, H, W, C)`` -> ``(N, H-1, W-1, 4C)``: the 2x2 windows, in (kh, kw, c) order."""
    return np.concatenate([x[:, :-1, :-1], x[:, :-1, 1:], x[:, 1:, :-1], x[:, 1:, 1:]], axis=-1)


def _conv_matrix(conv: nn.Conv2d) -> np.ndarray:
    """A 2x2 conv's weight ``(out, c, kh, kw)`` as ``(kh*kw*c, out)`` for patches in (kh, kw, c) order."""
    w = conv.weight.detach().numpy()
    return np.ascontiguousarray(w.transpose(2, 3, 1, 0).reshape(-1, w.shape[0]))


class NumpyConvNets:
    """Numpy copies of K nets with a :class:`ConvEncoder` and linear heads, forwarded row-wise.

    Args:
        nets: The nets (their ``encoder`` a ConvEncoder; ``heads(net)`` the linear layers on it).
        heads: ``heads(net) -> [nn.Linear | nn.ReLU, ...]`` per output: each output is its layers
            applied in turn to the encoder's features (e.g. a unit's ``[[pi], [v]]``, a router's
            ``[[head.0, ReLU, head.2], [v]]``).
    """

    def __init__(self, nets: Sequence[nn.Module], heads):
        self.nets = list(nets)
        self.heads = heads
        #: Rows forwarded through each net so far.
        self.rows = np.zeros(len(self.nets), np.int64)
        self.refresh()

    @staticmethod
    def supports(nets: Sequence[nn.Module]) -> bool:
        """True when every net's encoder is a ConvEncoder of 2x2, stride-1, unpadded convolutions."""
        for net in nets:
            enc = getattr(net, "encoder", None)
            if type(enc) is not ConvEncoder:
                return False
            for conv in (enc.conv[0], enc.conv[2]):
                if conv.kernel_size != (2, 2) or conv.stride != (1, 1) or conv.padding != (0, 0) or conv.groups != 1:
                    return False
            side = enc.fc[0].in_features // enc.conv[2].out_channels
            if round(side ** 0.5) ** 2 != side:  # square observations only (the fc's column order)
                return False
        return True

    def hooked(self) -> bool:
        """True when a forward hook watches one of the nets or their modules (e.g. a
        :class:`~synth.ppo.pools.ForwardCounter`): the numpy forward would bypass it, so the caller
        forwards in torch."""
        return hooked(self.nets)

    def refresh(self) -> None:
        """Take the nets' current weights (call after every change of them, e.g. each update)."""
        def lin(m: nn.Linear) -> tuple[np.ndarray, np.ndarray]:
            return np.ascontiguousarray(m.weight.detach().numpy().T), m.bias.detach().numpy().copy()

        self.fc, self.outs = [], []
        c1, c2 = [], []
        for net in self.nets:
            enc = net.encoder
            c1.append((_conv_matrix(enc.conv[0]), enc.conv[0].bias.detach().numpy()))
            c2.append((_conv_matrix(enc.conv[2]), enc.conv[2].bias.detach().numpy()))
            fc, channels = enc.fc[0], enc.conv[2].out_channels
            side = round((fc.in_features // channels) ** 0.5)
            # torch flattens (c2, h, w); the patches keep channels last, (h, w, c2): permute fc's columns
            w = fc.weight.detach().numpy().reshape(fc.out_features, channels, side, side).transpose(0, 2, 3, 1)
            self.fc.append((np.ascontiguousarray(w.reshape(fc.out_features, -1).T), fc.bias.detach().numpy().copy()))
            self.outs.append([[lin(m) if isinstance(m, nn.Linear) else None for m in layers] for layers in self.heads(net)])
        # the convolutions' weights stacked over the nets: gathered per row (they are small)
        self.c1 = (np.stack([w for w, _ in c1]), np.stack([b for _, b in c1]))
        self.c2 = (np.stack([w for w, _ in c2]), np.stack([b for _, b in c2]))
        self.widths = [layers[-1][0].shape[1] for layers in self.outs[0]]
        # heads that are one linear layer each: concatenated and stacked, gathered per row too
        self.linear_heads = all(len(layers) == 1 for layers in self.outs[0])
        if self.linear_heads:
            self.heads_w = np.stack([np.concatenate([layers[0][0] for layers in outs], 1) for outs in self.outs])
            self.heads_b = np.stack([np.concatenate([layers[0][1] for layers in outs]) for outs in self.outs])

    @staticmethod
    def _apply(y: np.ndarray, layers: list) -> np.ndarray:
        for layer in layers:
            if layer is None:
                y = np.maximum(y, 0)
            else:
                y = y @ layer[0]
                y += layer[1]
        return y

    def __call__(self, obs: np.ndarray, units: np.ndarray | None = None) -> list[np.ndarray]:
        """The outputs (float32, one array per head) of row ``i`` through net ``units[i]`` (net 0 for
        every row when ``units`` is None)."""
        n = len(obs)
        x = obs.astype(np.float32, copy=False)
        if units is None or (units == units[0]).all():  # one net: plain 2-D matmuls
            k = 0 if units is None else int(units[0])
            self.rows[k] += n
            p = _patches(x)
            h = p.reshape(-1, p.shape[-1]) @ self.c1[0][k]
            h += self.c1[1][k]
            np.maximum(h, 0, out=h)
            q = _patches(h.reshape(n, *p.shape[1:3], -1))
            h = q.reshape(-1, q.shape[-1]) @ self.c2[0][k]
            h += self.c2[1][k]
            np.maximum(h, 0, out=h)
            f = h.reshape(n, -1) @ self.fc[k][0]
            f += self.fc[k][1]
            np.maximum(f, 0, out=f)
            return [self._apply(f, layers) for layers in self.outs[k]]
        # several nets: the convolutions as batched matmuls with each row's own net's weights, the
        # (large) fc weights one matmul per net on its rows
        groups = [(int(k), units == k) for k in np.unique(units)]
        for k, rows in groups:
            self.rows[k] += int(rows.sum())
        p = _patches(x)
        h = p.reshape(n, -1, p.shape[-1]) @ self.c1[0][units]
        h += self.c1[1][units][:, None]
        np.maximum(h, 0, out=h)
        q = _patches(h.reshape(n, *p.shape[1:3], -1))
        h = q.reshape(n, -1, q.shape[-1]) @ self.c2[0][units]
        h += self.c2[1][units][:, None]
        np.maximum(h, 0, out=h)
        h = h.reshape(n, -1)
        f = np.empty((n, self.fc[0][0].shape[1]), np.float32)
        for k, rows in groups:
            y = h[rows] @ self.fc[k][0]
            y += self.fc[k][1]
            f[rows] = y
        np.maximum(f, 0, out=f)
        if self.linear_heads:
            y = (f[:, None] @ self.heads_w[units])[:, 0]
            y += self.heads_b[units]
            return np.split(y, np.cumsum(self.widths)[:-1], axis=1)
        outs = [np.empty((n, w), np.float32) for w in self.widths]
        for k, rows in groups:
            for out, layers in zip(outs, self.outs[k]):
                out[rows] = self._apply(f[rows], layers)
        return outs


def hooked(nets: Sequence[nn.Module]) -> bool:
    """True when a forward hook (global, or on any module of ``nets``) would see their forwards: a
    fast path that bypasses the modules' calls must then leave them to torch."""
    from torch.nn.modules import module as torch_module

    if torch_module._global_forward_hooks or torch_module._global_forward_pre_hooks:
        return True
    return any(m._forward_hooks or m._forward_pre_hooks for net in nets for m in net.modules())


def unit_heads(net: nn.Module) -> list[list[nn.Module]]:
    """A :class:`~synth.nets.policy.PolicyNet`'s outputs: action logits, value."""
    return [[net.pi], [net.v]]


def router_heads(net: nn.Module) -> list[list[nn.Module]]:
    """A :class:`~synth.nets.policy.RouterNet`'s outputs: its MLP's logits, value."""
    return [list(net.head), [net.v]]
