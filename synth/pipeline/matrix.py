"""Sweeps as data: a ``matrix:`` entry expands one pipeline node into its grid.

::

    finetune_sweep:
      stage: finetune
      name: finetune_h{horizon}         # optional; the default rule is below
      matrix: {seed: [0, 1, 2], horizon: [1, 5, 10, 20, 50]}
      inputs: {student: distill}
    evaluate_sweep:
      stage: evaluate
      matrix: {seed: [0, 1, 2], horizon: [1, 5, 10, 20, 50]}
      inputs: {student: finetune_sweep}  # evaluate of h10_s1 reads finetune of h10_s1

Naming rule: without ``name:``, an expanded node is ``<node>_<a><value>`` for each axis, where
``<a>`` is the axis's first letter, the axes in the order written but ``seed`` always last:
``finetune_sweep_h10_s1``. (Seed last, so reports group a row's seeds by the ``_s<n>``
suffix.) A ``name:`` template (``finetune_h{horizon}``) names the nodes itself; ``seed`` is
added as ``_s<seed>`` when the template does not mention it. Values are written with ``.``
as ``p`` and ``-`` as ``m`` (``lr0p001``).

An axis is a config field of the node's stage (each expanded node sets it), or an axis of one
of the node's matrix inputs (it only picks which expansion of the input to read: ``distill``
over ``k`` reads ``regimes`` of the same ``k``). Inputs follow shared axes: an input that is a
matrix node is read at the same values of its axes, which the reading node must have too; an
input without matrix is shared by every expanded node. The expanded nodes are ordinary nodes:
``--set`` and its globs apply to their names.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from synth.errors import ConfigError, did_you_mean

NAME = re.compile(r"^[A-Za-z0-9_]+$")


@dataclass(frozen=True)
class Matrix:
    """One matrix node: its axes (in naming order) and its expansion by axis values."""

    template: str
    axes: dict[str, list[Any]]
    nodes: dict[tuple, str]

    def node_for(self, values: dict[str, Any]) -> str | None:
        """The expanded node at ``values`` (a superset of this matrix's axes), None if off-grid."""
        return self.nodes.get(tuple(values[a] for a in self.axes))


def _value_text(value: Any) -> str:
    text = str(value).lower() if isinstance(value, bool) else str(value)
    return text.replace(".", "p").replace("-", "m")


def _ordered_axes(where: str, matrix: Any) -> dict[str, list[Any]]:
    if not isinstance(matrix, dict) or not matrix:
        raise ConfigError(f"{where}.matrix: expected a mapping of axis to a list of values, got {matrix!r}")
    axes = {}
    for axis, values in matrix.items():
        if not isinstance(values, list) or not values or any(isinstance(v, (dict, list)) for v in values):
            raise ConfigError(f"{where}.matrix.{axis}: expected a non-empty list of values, got {values!r}")
        if len(set(map(repr, values))) != len(values):
            raise ConfigError(f"{where}.matrix.{axis}: values repeat: {values!r}")
        axes[str(axis)] = values
    if "seed" in axes:
        axes["seed"] = axes.pop("seed")
    return axes


def _name(where: str, template: str | None, axes: dict[str, list[Any]], values: tuple) -> str:
    named = dict(zip(axes, values))
    if template is None:
        return where + "".join(f"_{axis[0]}{_value_text(v)}" for axis, v in named.items())
    try:
        name = template.format(**{a: _value_text(v) for a, v in named.items()})
    except (KeyError, IndexError, ValueError) as exc:
        raise ConfigError(f"{where}.name: template {template!r} names no axis {exc}; axes: {', '.join(axes)}") from None
    if "seed" in named and "{seed}" not in template:
        name += f"_s{_value_text(named['seed'])}"
    return name


def expand(path: Path, stages: dict[str, dict], fields_of) -> tuple[dict[str, dict], dict[str, dict], dict[str, Matrix]]:
    """Expand every ``matrix:`` node of a pipeline's ``stages`` mapping.

    Args:
        path: The pipeline file (for messages).
        stages: Node name -> entry, as written.
        fields_of: ``fn(stage name) -> (config field names, input slot names)``.

    Returns:
        ``(stages, axes, matrices)``: the expanded mapping (inputs pointing at expanded nodes),
        each expanded node's axis values, and each matrix node by its name in the file.
    """
    matrices: dict[str, Matrix] = {}
    axes_of: dict[str, dict] = {}
    out: dict[str, dict] = {}
    plain = {n for n, e in stages.items() if "matrix" not in e}
    for where, entry in stages.items():
        if "matrix" not in entry:
            out[where] = entry
            continue
        entry = dict(entry)
        axes = _ordered_axes(where, entry.pop("matrix"))
        template = entry.pop("name", None)
        if template is not None and not isinstance(template, str):
            raise ConfigError(f"{where}.name: expected a string template such as '{where}_h{{horizon}}', got {template!r}")
        fields, slots = fields_of(str(entry.get("stage", where)))
        wiring = dict(entry.get("inputs") or {})
        for slot in slots:  # default wiring: slot `x` read from node `x`, which may be a matrix node
            if slot not in wiring and slot in stages and slot != where:
                wiring[slot] = slot
        _check_axes(where, axes, entry, fields, wiring, matrices, stages)
        nodes: dict[tuple, str] = {}
        for values in itertools.product(*axes.values()):
            name = _name(where, template, axes, values)
            if not NAME.match(name):
                raise ConfigError(f"{where}: expanded name `{name}` has characters other than letters, digits and _")
            if name in out or name in plain or name in nodes.values():
                raise ConfigError(f"{where}: expanded name `{name}` clashes with another node of {path.stem}; "
                                  "give the matrix a `name:` template")
            named = dict(zip(axes, values))
            node = {k: v for k, v in entry.items() if k != "inputs"}
            node.update({a: v for a, v in named.items() if a in fields})
            node["inputs"] = _follow(where, name, wiring, named, matrices)
            nodes[values] = name
            out[name], axes_of[name] = node, named
        matrices[where] = Matrix(where, axes, nodes)
    for where, entry in out.items():
        if where in plain:
            for slot, src in (entry.get("inputs") or {}).items():
                if src in matrices:
                    raise ConfigError(f"{where}.inputs.{slot}: `{src}` is a matrix over {', '.join(matrices[src].axes)}; "
                                      f"read one of its nodes ({', '.join(list(matrices[src].nodes.values())[:3])}, ...) "
                                      f"or give {where} the same matrix")
    return out, axes_of, matrices


def _check_axes(where: str, axes: dict, entry: dict, fields: set[str], wiring: dict, matrices: dict, stages: dict) -> None:
    """Each axis must be a config field of the stage or an axis of a matrix input; never also set by hand."""
    inherited = {a for src in wiring.values() if src in matrices for a in matrices[src].axes}
    for axis in axes:
        if axis in entry:
            raise ConfigError(f"{where}: `{axis}` is both a matrix axis and a value; keep one")
        if axis not in fields and axis not in inherited:
            ahead = [s for s in wiring.values() if s in stages and "matrix" in stages[s] and s not in matrices]
            hint = f" (matrix inputs must come first in the file: {', '.join(ahead)})" if ahead else ""
            raise ConfigError(f"{where}.matrix: bad axis `{axis}`: neither a config field of its stage nor an axis "
                              f"of a matrix input.{did_you_mean(axis, sorted(fields | inherited))}{hint}")


def _follow(where: str, name: str, wiring: dict, named: dict, matrices: dict) -> dict:
    """The expanded node's inputs: a matrix input read at the same axis values."""
    inputs = {}
    for slot, src in wiring.items():
        if src not in matrices:
            inputs[slot] = src
            continue
        missing = [a for a in matrices[src].axes if a not in named]
        if missing:
            raise ConfigError(f"{where}.inputs.{slot}: `{src}` is a matrix over {', '.join(missing)}, which {where} "
                              f"is not; add {', '.join(missing)} to its matrix")
        target = matrices[src].node_for(named)
        if target is None:
            at = ", ".join(f"{a}={named[a]}" for a in matrices[src].axes)
            raise ConfigError(f"{name}.inputs.{slot}: `{src}` has no node at {at}")
        inputs[slot] = target
    return inputs
