"""The chapter's internal inconsistencies the code had to resolve, each with the reading it took.

Every number on the chapter's side is read from ``paper.yaml``; every number on ours is computed
here (a bound, a least entropy, a parameter count of the nets as the code builds them), so the
section states no figure by hand.
"""

from __future__ import annotations

import re

from synth.report.paper import paper_entry, paper_envs

#: The chapter's primary routing setting (Section 5.7): K units, commitment k_min = k_max = H, and the
#: usage-threshold band of the penalty.
K, H, BAND = 6, 10, (0.10, 0.40)
#: ViZDoom's frames and actions as the chapter states them: 4 stacked 84x84 greyscale frames, 8 button combinations.
VIZDOOM_OBS, VIZDOOM_ACTIONS = (4, 84, 84), 8


def band_entropy_floor(k: int = K, low: float = BAND[0], high: float = BAND[1]) -> float:
    """Least entropy (nats) of a usage vector with every share in ``[low, high]``: a vertex of that
    polytope, as many shares at ``high`` as fit, one remainder, the rest at ``low``.

    >>> round(band_entropy_floor(), 3)
    1.609
    """
    from synth.graph import usage_entropy

    n_high = int((1 - k * low) // (high - low))
    rest = 1 - n_high * high - (k - n_high - 1) * low
    return usage_entropy([high] * n_high + [rest] + [low] * (k - n_high - 1))


def stated_cnn_params(k: int = K) -> tuple[int, int]:
    """Parameters of one unit and of the whole graph (K units and a router with its own encoder) built
    from the chapter's stated pixel CNN (:class:`~synth.nets.policy.NatureEncoder`) on ViZDoom's frames."""
    from synth.nets.policy import PolicyNet, RouterNet

    count = lambda net: sum(p.numel() for p in net.parameters())  # noqa: E731
    unit = count(PolicyNet("nature", VIZDOOM_OBS, VIZDOOM_ACTIONS))
    return unit, k * unit + count(RouterNet("nature", VIZDOOM_OBS, k))


def _numbers(cells: list[str]) -> list[float]:
    return [float(re.match(r"-?[\d.]+", c).group()) for c in cells]


def inconsistencies_section() -> list[str]:
    """Markdown: the four inconsistencies of Section 5.7's tables, the chapter's numbers beside ours."""
    t10, t9 = paper_entry("5.10", "any"), paper_entry("5.9", "any")
    per_env = [e for e in (paper_entry("5.10", env) for env in paper_envs("5.10")) if e is not None]
    calls = _numbers([e.rows["hard"]["call_duration"] for e in per_env])
    forced = _numbers([e.rows["hard"]["forced_pct"] for e in per_env])
    entropies = _numbers([e.rows["hard"]["usage_entropy"] for e in per_env])
    unit, graph = stated_cnn_params()
    floor = band_entropy_floor()
    return [
        "## The chapter's internal inconsistencies, and the reading the code took", "",
        f"1. **Mean call above k_max.** Table 5.10 gives hard routing's mean call as {min(calls):.1f}-{max(calls):.1f} "
        f"steps (mean {t10.rows['hard (mean)']['call_duration']}) at k_min = k_max = H = {H}, where no call can last "
        f"more than H steps. Reading: the executor ends every call at k_max; the mean call is at most H (the last "
        "call of an episode is cut short), and is reported as measured.",
        f"2. **Forced returns below 100% with k_min = k_max.** Table 5.10's forced returns are {min(forced):.1f}-"
        f"{max(forced):.1f}% (mean {t10.rows['hard (mean)']['forced_pct']}%), but with k_min = k_max every call that "
        "its episode does not end is forced. Reading: fixed commitment reports 100%; the chapter's figures need a "
        "learned return decision between the bounds, which the code offers as `k_min < horizon` (a return head per "
        "unit, issue #29) and reports separately.",
        f"3. **Usage entropy below the floor of its own band.** With K={K} and every unit's usage held in "
        f"[{BAND[0]:.2f}, {BAND[1]:.2f}] by the usage-threshold penalty, the usage entropy is at least "
        f"{floor:.3f} nats (as many shares at the top of the band as fit, one remainder, the rest at its bottom: computed); Table 5.10 "
        f"gives {min(entropies):.2f}-{max(entropies):.2f} (mean {t10.rows['hard (mean)']['usage_entropy']}). "
        "Reading: the band is enforced as stated (a penalty, not a constraint), so hard routing's entropy is "
        "reported as measured; a value under the floor means the band was violated, and the routing tables say so.",
        f"4. **{t9.rows['hard']['params_m']}M parameters for its stated CNN.** Table 5.9 gives "
        f"{t9.rows['hard']['params_m']}M parameters for each method at K={K}; the stated CNN (conv 32 8x8 s4, "
        f"conv 64 4x4 s2, conv 64 3x3 s1, linear 256) on ViZDoom's {'x'.join(map(str, VIZDOOM_OBS))} frames has "
        f"{unit:,} parameters per unit with its heads, {graph:,} ({graph / 1e6:.2f}M) for {K} units and a router "
        "with its own encoder (counted from the nets the code builds). Reading: the code builds the stated "
        "architecture and counts its parameters; no width is scaled up to reach the chapter's figure.", ""]

