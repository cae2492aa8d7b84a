"""The executor: runs a policy graph in a Gymnasium env with call-and-return semantics.

One unit is active at a time. Delegation pushes the callee on a call stack; Return pops it.
Commitment ``(k_min, k_max)`` is enforced per invocation: a Return before ``k_min`` steps is
refused (the unit is asked once more, with ``ctx.return_refused``; a second Return is an
error), and an invocation that reaches ``k_max`` steps is force-returned before it decides
again. A maximum call depth and a bound on decisions per environment step keep cycles in the
graph from looping forever.

Steps of an invocation count every environment step taken while it is on the stack, its
callees' steps included. The root is never returned from and has no ``k_max``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from synth.errors import GraphError
from synth.graph.graph import CallContext, Delegate, PolicyGraph, Return
from synth.graph.trace import CallRecord, CallTransition, UnitBuffer

EndReason = Literal["returned", "forced", "episode_end", "depth_limit"]


@dataclass
class _Frame:
    unit: str
    caller: str | None
    depth: int
    start_step: int
    k_min: int
    k_max: int | None
    obs_at_call: Any
    record: CallRecord
    steps: int = 0
    reward: float = 0.0
    discounted: float = 0.0
    memory: dict = field(default_factory=dict)
    effect_achieved: bool | None = None
    last_callee: str | None = None


@dataclass
class EpisodeResult:
    """Everything one executed episode produced.

    Attributes:
        total_return: Sum of environment rewards.
        length: Environment steps.
        terminated / truncated: How the episode ended.
        success: ``info["is_success"]`` at the last step if the env reports it, else
            ``total_return > 0`` (MiniGrid's sparse reward).
        trace: One :class:`CallRecord` per invocation, in start order.
        acting: Name of the unit that chose each environment action.
        buffers: Unit-local step buffers, by unit.
        call_buffers: Call-level transitions, by caller.
    """

    total_return: float
    length: int
    terminated: bool
    truncated: bool
    success: bool
    trace: list[CallRecord]
    acting: list[str]
    buffers: dict[str, UnitBuffer]
    call_buffers: dict[str, list[CallTransition]]
    frames: list[Any] = field(default_factory=list)


class Session:
    """Execution state of one episode; drive it with :meth:`act` and :meth:`observe`.

    Usable with vectorised envs: keep one session per sub-environment.
    """

    def __init__(self, executor: Executor, obs: Any):
        self.ex = executor
        self.graph = executor.graph
        self.t = 0
        self.trace: list[CallRecord] = []
        self.acting: list[str] = []
        self.buffers: dict[str, UnitBuffer] = {n: UnitBuffer() for n in self.graph.units}
        self.call_buffers: dict[str, list[CallTransition]] = {n: [] for n in self.graph.units}
        self.stack: list[_Frame] = []
        self.done = False
        self._obs = obs
        self._pending_action: Any = None
        for unit in self.graph.units.values():
            unit.reset()
        self._push(self.graph.root, caller=None, obs=obs)

    # -- stack ----------------------------------------------------------------------------
    def _push(self, name: str, caller: str | None, obs: Any, probs: np.ndarray | None = None) -> None:
        bound = self.graph.commitment[name]
        depth = len(self.stack)
        record = CallRecord(unit=name, caller=caller, depth=depth, start_step=self.t,
                            router_probs=None if probs is None else [float(p) for p in probs])
        frame = _Frame(unit=name, caller=caller, depth=depth, start_step=self.t,
                       k_min=bound.k_min, k_max=None if name == self.graph.root else bound.k_max,
                       obs_at_call=obs, record=record)
        self.trace.append(record)
        self.stack.append(frame)
        self.graph.units[name].on_call(obs, self._ctx(frame))

    def _pop(self, ended: EndReason, obs: Any, effect: bool | None = None,
             terminated: bool = False, truncated: bool = False) -> None:
        frame = self.stack.pop()
        rec = frame.record
        rec.end_step, rec.duration, rec.reward, rec.ended = self.t, frame.steps, frame.reward, ended
        rec.effect_achieved = effect
        if self.stack:
            caller = self.stack[-1]
            caller.last_callee, caller.effect_achieved = frame.unit, effect
            self.call_buffers[caller.unit].append(CallTransition(
                caller=caller.unit, callee=frame.unit, s_call=frame.obs_at_call,
                reward=frame.discounted, done=terminated, truncated=truncated, s_return=obs,
                dt=frame.steps, ended=ended, start_step=frame.start_step,
            ))

    def _ctx(self, frame: _Frame, refused: bool = False) -> CallContext:
        return CallContext(unit=frame.unit, caller=frame.caller, depth=frame.depth, step=frame.steps,
                           k_min=frame.k_min, k_max=frame.k_max, origin_obs=frame.obs_at_call,
                           memory=frame.memory, effect_achieved=frame.effect_achieved,
                           last_callee=frame.last_callee, return_refused=refused)

    # -- checkpoints ----------------------------------------------------------------------
    def state_dict(self) -> dict:
        """The session between two steps as plain values and tensors (it loads with torch's
        ``weights_only=True``): its time, the call stack (each open call's unit, bounds, steps into
        it, rewards so far, observation at the call and memory), the trace, the acting units, the
        call-level transitions and the unit buffers. :meth:`Executor.restore` rebuilds it; a
        resumed episode then goes on exactly as this one would. The units' own state, if any, is
        theirs to save.

        Raises:
            GraphError: between :meth:`act` and :meth:`observe` (an action is pending).
        """
        if self._pending_action is not None:
            raise GraphError("state_dict() between act() and observe(): checkpoint a session between steps")
        record = {id(r): i for i, r in enumerate(self.trace)}
        return {
            "t": self.t, "done": self.done, "obs": _pack(self._obs), "acting": list(self.acting),
            "trace": [r.to_dict() for r in self.trace],
            "stack": [{**_pack_fields(frame, skip="record"), "record": record[id(frame.record)]} for frame in self.stack],
            "call_buffers": {u: [_pack_fields(tr) for tr in trs] for u, trs in self.call_buffers.items()},
            "buffers": {u: _pack_fields(buf) for u, buf in self.buffers.items()},
        }

    # -- stepping -------------------------------------------------------------------------
    @property
    def call_due(self) -> bool:
        """True when the next :meth:`act` starts at a routing decision of the root's callee level:
        the episode has just begun, or the active call has reached ``k_max`` and will be
        force-returned. A unit's own early Return cannot be foreseen, so False does not rule
        out a routing decision; batched callers use this to prepare the router's inputs."""
        top = self.stack[-1]
        return len(self.stack) == 1 or (top.k_max is not None and top.steps >= top.k_max)

    def resolve(self, action: Any) -> None:
        """Replace the action the last :meth:`act` returned.

        A unit of a batched trainer may return a placeholder so that every session first picks
        its acting unit and the acting units are then forwarded once each, on their envs only.
        """
        if self._pending_action is None:
            raise GraphError("resolve() called before act()")
        self._pending_action = action

    def act(self, obs: Any) -> Any:
        """Run routing decisions until a unit emits an environment action; return it."""
        if self.done:
            raise GraphError("episode is over: start a new session")
        self._obs = obs
        decisions = 0
        refused = False
        while True:
            top = self.stack[-1]
            if top.k_max is not None and top.steps >= top.k_max:
                self._pop("forced", obs)
                refused = False
                continue
            decisions += 1
            if decisions > self.ex.max_decisions_per_step:
                path = " -> ".join(r.unit for r in self.trace[-min(len(self.trace), 8):])
                raise GraphError(
                    f"{self.ex.max_decisions_per_step} routing decisions without an environment "
                    f"action at step {self.t} (last calls: {path}): the graph loops"
                )
            unit = self.graph.units[top.unit]
            decision = unit.decide(obs, self._ctx(top, refused))
            if isinstance(decision, Delegate):
                refused = False
                target = decision.target
                if not self.graph.has_edge(top.unit, target):
                    raise GraphError(f"unit `{top.unit}` delegated to `{target}` but there is no edge "
                                     f"{top.unit} -> {target}")
                if len(self.stack) >= self.ex.max_depth:
                    chain = " -> ".join(f.unit for f in self.stack) + f" -> {target}"
                    if self.ex.on_depth_limit == "error" or len(self.stack) == 1:
                        raise GraphError(f"call depth limit {self.ex.max_depth} exceeded: {chain}")
                    top.record.depth_limited += 1
                    self._pop("depth_limit", obs)
                    continue
                self._push(target, caller=top.unit, obs=obs, probs=getattr(unit, "last_probs", None))
                continue
            if isinstance(decision, Return):
                if len(self.stack) == 1:
                    raise GraphError(f"root unit `{top.unit}` returned; the root has no caller")
                if top.steps < top.k_min:
                    top.record.refused_returns += 1
                    if refused:
                        raise GraphError(f"unit `{top.unit}` returned twice before k_min={top.k_min} "
                                         f"(after {top.steps} steps); its early Return was refused")
                    refused = True
                    continue
                self._pop("returned", obs, effect=decision.effect_achieved)
                refused = False
                continue
            self._pending_action = decision
            self.acting.append(top.unit)
            return decision

    def observe(self, reward: float, next_obs: Any, terminated: bool, truncated: bool) -> None:
        """Record the outcome of the last action (every frame on the stack takes the step)."""
        if self._pending_action is None:
            raise GraphError("observe() called before act()")
        acting = self.stack[-1].unit
        if self.ex.record_buffers:
            self.buffers[acting].add(self._obs, self._pending_action, reward, next_obs,
                                     terminated, truncated, self.t)
        gamma = self.ex.gamma
        for frame in self.stack:
            frame.discounted += (gamma ** frame.steps) * float(reward)
            frame.steps += 1
            frame.reward += float(reward)
        self.t += 1
        self._pending_action = None
        self._obs = next_obs
        if terminated or truncated:
            while self.stack:
                self._pop("episode_end", next_obs, terminated=terminated, truncated=truncated)
            self.done = True


class Executor:
    """Runs a :class:`PolicyGraph` in Gymnasium environments.

    Args:
        graph: The policy graph.
        max_depth: Maximum call-stack depth (the root counts as one level).
        max_decisions_per_step: Routing decisions allowed between two environment actions.
        gamma: Discount for call-level rewards (``sum_i gamma^i r_{t+i}`` over a call).
        on_depth_limit: ``"error"`` raises; ``"return"`` force-returns the unit that tried to
            delegate past the limit (its record ends ``"depth_limit"``).
        record_buffers: Keep unit-local step buffers (observations are stored by reference).
    """

    def __init__(self, graph: PolicyGraph, max_depth: int = 8, max_decisions_per_step: int = 64,
                 gamma: float = 0.99, on_depth_limit: Literal["error", "return"] = "error",
                 record_buffers: bool = True):
        if max_depth < 1:
            raise GraphError(f"max_depth must be >= 1, got {max_depth}")
        if on_depth_limit not in ("error", "return"):
            raise GraphError(f"on_depth_limit must be 'error' or 'return', got {on_depth_limit!r}")
        self.graph = graph
        self.max_depth = max_depth
        self.max_decisions_per_step = max_decisions_per_step
        self.gamma = gamma
        self.on_depth_limit = on_depth_limit
        self.record_buffers = record_buffers

    def start(self, obs: Any) -> Session:
        """Begin an episode at observation ``obs``."""
        return Session(self, obs)

    def restore(self, state: dict) -> Session:
        """The session :meth:`Session.state_dict` saved, on this executor's graph (no unit is reset or
        called: the session goes on where it stood)."""
        session = Session.__new__(Session)
        session.ex, session.graph = self, self.graph
        session.t, session.done, session._obs = state["t"], state["done"], _unpack(state["obs"])
        session._pending_action = None
        session.acting = list(state["acting"])
        session.trace = [CallRecord(**r) for r in state["trace"]]
        session.stack = [_Frame(**{k: _unpack(v) for k, v in f.items() if k != "record"}, record=session.trace[f["record"]])
                         for f in state["stack"]]
        session.call_buffers = {u: [CallTransition(**{k: _unpack(v) for k, v in tr.items()}) for tr in trs]
                                for u, trs in state["call_buffers"].items()}
        session.buffers = {u: UnitBuffer(**{k: _unpack(v) for k, v in buf.items()}) for u, buf in state["buffers"].items()}
        return session

    def run_episode(self, env, seed: int | None = None, max_steps: int | None = None,
                    options: dict | None = None,
                    on_step: Callable[[Session, Any, dict], None] | None = None,
                    keep_frames: bool = False) -> EpisodeResult:
        """Run one episode of ``env`` under the graph.

        Args:
            env: A Gymnasium env.
            seed: Passed to ``env.reset``.
            max_steps: Truncate after this many steps (on top of the env's own limit).
            on_step: Called after every step with ``(session, obs, info)``.
            keep_frames: Also return ``env.render()`` after each step (needs an rgb_array env).
        """
        obs, info = env.reset(seed=seed, options=options)
        session = self.start(obs)
        total, terminated, truncated = 0.0, False, False
        frames = [env.render()] if keep_frames else []
        while not session.done:
            action = session.act(obs)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            if max_steps is not None and session.t + 1 >= max_steps:
                truncated = True
            session.observe(reward, obs, terminated, truncated)
            if keep_frames:
                frames.append(env.render())
            if on_step:
                on_step(session, obs, info)
        success = bool(info["is_success"]) if "is_success" in info else total > 0
        return EpisodeResult(total_return=total, length=session.t, terminated=bool(terminated),
                             truncated=bool(truncated), success=success, trace=session.trace,
                             acting=session.acting, buffers=session.buffers,
                             call_buffers=session.call_buffers, frames=frames)


def _pack(value: Any) -> Any:
    """``value`` with numpy arrays as tensors (``{"__ndarray__": tensor}``), for a ``weights_only`` load."""
    if isinstance(value, np.ndarray):
        import torch

        return {"__ndarray__": torch.from_numpy(np.ascontiguousarray(value).copy())}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _pack(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_pack(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise GraphError(f"cannot checkpoint a session holding a {type(value).__name__} (arrays, numbers, strings, "
                     "lists and dicts only)")


def _unpack(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__ndarray__"}:
            return value["__ndarray__"].numpy()
        return {k: _unpack(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_unpack(v) for v in value]
    return value


def _pack_fields(obj: Any, skip: str | None = None) -> dict:
    """A dataclass's fields, packed (:func:`_pack`)."""
    return {f.name: _pack(getattr(obj, f.name)) for f in fields(obj) if f.name != skip}
