"""Collection-time forwards of the graph's conv nets in numpy: each row through its own unit's weights.

During collection a unit is forwarded on the handful of rows it acts in (2 on average at K=5,
8 envs), where torch's per-op dispatch (~15 ops, ~100 us per small forward on this CPU) costs far
more than the arithmetic. :class:`NumpyConvNets` holds float32 numpy copies of K nets of the
:class:`~synth.distill.nets.ConvEncoder` family (taken with :meth:`~NumpyConvNets.refresh` at the
start of each rollout) and forwards a batch of rows in which row ``i`` uses net ``units[i]``: the
2x2 convolutions as matmuls over patches, one matmul per acting net and layer on that net's rows
only. Exactly one net's weights touch each row, as in the per-unit torch forward (the compute
claim of hard routing), and the same float32 arithmetic up to summation order (logits within
~1e-6 of torch's, checked in tests/finetune/test_infer.py).

Nets of another architecture (MLP, the pixel ``nature`` CNN) are not supported
(:meth:`NumpyConvNets.supports` is False) and keep the torch forward.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from torch import nn

from synth.distill.nets import ConvEncoder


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
            if int(round(side ** 0.5)) ** 2 != side:  # square observations only (the fc's column order)
                return False
        return True

    def refresh(self) -> None:
        """Take the nets' current weights (call after every change of them, e.g. each update)."""
        self.layers = []
        for net in self.nets:
            enc = net.encoder
            c2 = enc.conv[2].out_channels
            fc = enc.fc[0]
            hidden = fc.out_features
            # torch flattens (c2, h, w); the patches keep channels last, (h, w, c2): permute fc's columns
            side = fc.in_features // c2
            h = int(round(side ** 0.5))
            fc_w = fc.weight.detach().numpy().reshape(hidden, c2, h, side // h).transpose(0, 2, 3, 1).reshape(hidden, -1)
            outs = []
            for layers in self.heads(net):
                outs.append([(np.ascontiguousarray(m.weight.detach().numpy().T), m.bias.detach().numpy().copy())
                             if isinstance(m, nn.Linear) else None for m in layers])
            self.layers.append({
                "c1": (_conv_matrix(enc.conv[0]), enc.conv[0].bias.detach().numpy().copy()),
                "c2": (_conv_matrix(enc.conv[2]), enc.conv[2].bias.detach().numpy().copy()),
                "fc": (np.ascontiguousarray(fc_w.T), fc.bias.detach().numpy().copy()),
                "outs": outs,
            })

    def __call__(self, obs: np.ndarray, units: np.ndarray | None = None) -> list[np.ndarray]:
        """The outputs (float32, one array per head) of row ``i`` through net ``units[i]`` (net 0 for
        every row when ``units`` is None)."""
        n = len(obs)
        if units is None:
            groups = [(0, np.arange(n))]
        else:
            groups = [(int(k), np.flatnonzero(units == k)) for k in np.unique(units)]
        x = obs.astype(np.float32, copy=False)
        p1 = _patches(x)
        outs: list[np.ndarray] | None = None
        for k, rows in groups:
            self.rows[k] += len(rows)
            lay = self.layers[k]
            whole = len(rows) == n
            m = len(rows)
            p = p1 if whole else p1[rows]
            # 2-D matmuls throughout (a stacked operand would make numpy loop over tiny matmuls)
            w, b = lay["c1"]
            h = p.reshape(-1, p.shape[-1]) @ w
            h += b
            np.maximum(h, 0, out=h)
            w, b = lay["c2"]
            q = _patches(h.reshape(m, *p.shape[1:3], -1))
            h = q.reshape(-1, q.shape[-1]) @ w
            h += b
            np.maximum(h, 0, out=h)
            w, b = lay["fc"]
            f = h.reshape(m, -1) @ w
            f += b
            np.maximum(f, 0, out=f)
            results = []
            for layers in lay["outs"]:
                y = f
                for layer in layers:
                    if layer is None:
                        y = np.maximum(y, 0)
                    else:
                        y = y @ layer[0]
                        y += layer[1]
                results.append(y)
            if whole:
                return results
            if outs is None:
                outs = [np.zeros((n, r.shape[1]), np.float32) for r in results]
            for out, r in zip(outs, results):
                out[rows] = r
        return outs


def unit_heads(net: nn.Module) -> list[list[nn.Module]]:
    """A :class:`~synth.distill.nets.PolicyNet`'s outputs: action logits, value."""
    return [[net.pi], [net.v]]


def router_heads(net: nn.Module) -> list[list[nn.Module]]:
    """A :class:`~synth.distill.nets.RouterNet`'s outputs: its MLP's logits, value."""
    return [list(net.head), [net.v]]
