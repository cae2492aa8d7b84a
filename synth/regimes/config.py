"""Config of the ``regimes`` stage (Section 5.6, "Teacher, saliency, and regime discovery").

One frozen dataclass, one line of documentation under each field. Every value is what the user
set; derived values (the K values actually fitted, whether K is forced, ...) are properties.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from synth.errors import ConfigError, did_you_mean

Feature = Literal["saliency", "raw", "hidden", "random"]
Method = Literal["kmeans", "hmm"]
RandomMode = Literal["segment", "frame"]


@dataclass(frozen=True)
class RegimesConfig:
    """Regime discovery: features -> PCA -> K-means sweep (or HMM, or random) -> smoothing."""

    feature: Feature = "saliency"
    """What is clustered: saliency maps, raw observations, teacher hidden states, or random labels."""

    method: Method = "kmeans"
    """K-means over ``ks`` with silhouette selection, or the DDO-style Gaussian HMM baseline."""

    ks: tuple[int, ...] = (2, 3, 4, 5, 6)
    """K values swept by K-means; the silhouette-selected one is used unless ``k`` is set."""

    k: int | None = None
    """Forces K (the sweep is still recorded). Required for ``method='hmm'`` and ``feature='random'``."""

    match_k: bool = False
    """Take K from the `reference` input (another regimes run), so a baseline uses the selected K of the run it is compared with."""

    pca_variance: float = 0.95
    """Fraction of variance the PCA embedding keeps, in (0, 1]; 1.0 keeps every component."""

    smoothing: bool = True
    """Per-episode temporal smoothing of the labels; False is the "no temporal smoothing" baseline."""

    window: int = 5
    """Majority-filter window W (frames, odd, centred, truncated at episode edges)."""

    min_len: int = 3
    """Minimum segment length L_min (frames) enforced by the merge after the majority filter."""

    silhouette_sample: int = 10_000
    """Frames (seeded uniform sample, same for every K) on which silhouette is computed when N is larger."""

    random_mode: RandomMode = "segment"
    """Random baseline: one random label per segment of random length, or one per frame."""

    random_segment_mean: float = 20.0
    """Random baseline, segment mode: mean segment length (frames) before truncation at episode end."""

    random_segment_min: int = 3
    """Random baseline, segment mode: shortest segment length drawn (frames)."""

    n_init: int = 4
    """K-means restarts (k-means++ seeding each); the run with the lowest inertia is kept."""

    hmm_iter: int = 50
    """Maximum EM (Baum-Welch) iterations of the Gaussian HMM."""

    seed: int = 0
    """Seed of PCA, K-means, the silhouette sample, the HMM and the random baseline."""

    def __post_init__(self) -> None:
        # Lists from YAML or Python become tuples so the config stays hashable; this is a
        # coercion of what the user set, not a derived value.
        if isinstance(self.ks, list):
            object.__setattr__(self, "ks", tuple(self.ks))
        _check_choice("feature", self.feature, Feature)
        _check_choice("method", self.method, Method)
        _check_choice("random_mode", self.random_mode, RandomMode)
        if not isinstance(self.ks, tuple) or not self.ks:
            raise ConfigError(f"regimes.ks: expected a non-empty list of integers >= 2, got {self.ks!r}")
        for value in self.ks:
            _check_int("ks", value, minimum=2)
        if len(set(self.ks)) != len(self.ks):
            raise ConfigError(f"regimes.ks: expected distinct K values, got {list(self.ks)!r}")
        if self.k is not None:
            _check_int("k", self.k, minimum=2)
        if not isinstance(self.pca_variance, (int, float)) or isinstance(self.pca_variance, bool) or not (
            0.0 < self.pca_variance <= 1.0
        ):
            raise ConfigError(f"regimes.pca_variance: expected a fraction in (0, 1], got {self.pca_variance!r}")
        if not isinstance(self.smoothing, bool):
            raise ConfigError(f"regimes.smoothing: expected true or false, got {self.smoothing!r}")
        _check_int("window", self.window, minimum=1)
        if self.window % 2 == 0:
            raise ConfigError(
                f"regimes.window: expected an odd window (centred on the frame), got {self.window}"
            )
        _check_int("min_len", self.min_len, minimum=1)
        _check_int("silhouette_sample", self.silhouette_sample, minimum=100)
        _check_int("random_segment_min", self.random_segment_min, minimum=1)
        if (
            not isinstance(self.random_segment_mean, (int, float))
            or isinstance(self.random_segment_mean, bool)
            or self.random_segment_mean < self.random_segment_min
        ):
            raise ConfigError(
                "regimes.random_segment_mean: expected a number >= random_segment_min "
                f"({self.random_segment_min}), got {self.random_segment_mean!r}"
            )
        _check_int("n_init", self.n_init, minimum=1)
        _check_int("hmm_iter", self.hmm_iter, minimum=1)
        _check_int("seed", self.seed, minimum=0)
        if self.match_k and self.k is not None:
            raise ConfigError(f"regimes.match_k: K comes from the reference run, so k must be null, got k={self.k}")
        if self.method == "hmm" and self.k is None and not self.match_k:
            raise ConfigError(
                "regimes.k: method='hmm' needs a fixed number of states, got k=None "
                "(the paper's DDO-style baseline uses k=2)"
            )
        if self.feature == "random" and self.k is None and not self.match_k:
            raise ConfigError(
                "regimes.k: feature='random' needs the K of the run it is compared with, got k=None"
            )
        if self.feature == "random" and self.method != "kmeans":
            raise ConfigError(
                f"regimes.method: feature='random' draws labels without a method; "
                f"expected method='kmeans' (the default), got {self.method!r}"
            )

    @property
    def fixed_k(self) -> bool:
        """True when K is forced by ``k`` rather than selected by silhouette."""
        return self.k is not None

    @property
    def ks_to_fit(self) -> tuple[int, ...]:
        """K values K-means is fitted for: ``ks`` plus a forced ``k``, ascending."""
        return tuple(sorted(set(self.ks) | ({self.k} if self.k is not None else set())))

    @property
    def needs_features(self) -> bool:
        """False for the random baseline, which only needs the episode structure."""
        return self.feature != "random"


def _check_choice(name: str, value: object, choices_type: object) -> None:
    choices = get_args(choices_type)
    if value not in choices:
        hint = did_you_mean(str(value), [str(c) for c in choices])
        raise ConfigError(
            f"regimes.{name}: expected one of {', '.join(repr(c) for c in choices)}, got {value!r}.{hint}"
        )


def _check_int(name: str, value: object, *, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"regimes.{name}: expected an integer >= {minimum}, got {value!r}")
