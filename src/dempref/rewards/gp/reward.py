"""The GP reward as one value a learner is given: ``LearnerSpec(reward="gp", ...)``.

:class:`GPReward` is a plain description (kernel, lengthscale, signal scale,
number of random features, seed), JSON-ready. :meth:`GPReward.bind` fits it to a
query source: the standardization constants (and the median lengthscale) come
from ``reference_size`` trajectories of the source, drawn with a fixed seed so
that the feature map does not depend on the learner's randomness, and the
result holds everything the learner needs: the map ``Phi -> z``, the source in
``z``-space for the search, the Gaussian-prior belief and its sampler settings.

The CLI, the experiments and the app describe it by the ``gp_*`` fields of a
:class:`~dempref.learner_spec.LearnerSpec` with ``reward="gp"``
(:meth:`~dempref.learner_spec.LearnerSpec.reward_model` makes the :class:`GPReward`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from dempref.core.belief import BeliefSamples, SamplerSettings
from dempref.core.choice import ChoiceModel
from dempref.core.metrics import linear_fits
from dempref.errors import InputError
from dempref.rewards.base import FIT_SIZE, NORMALIZER_SEED
from dempref.rewards.gp.belief import GP_SAMPLER, GaussianBelief
from dempref.rewards.gp.features import MEDIAN, RandomFeatures
from dempref.rewards.gp.kernels import KERNELS, check_lengthscale
from dempref.rewards.gp.source import FeatureMappedQueries
from dempref.util._checks import check_choice, check_positive_int

REFERENCE_SEED = 0
"""Seed of the draw of the standardization trajectories from the source."""


@dataclass(frozen=True)
class GPReward:
    """A Gaussian-process reward over standardized trajectory features.

    Attributes:
        kernel: ``"rbf"``, ``"matern32"`` or ``"matern52"``.
        lengthscale: in standardized feature units: a number, one per feature,
            or ``"median"`` (the median distance between standardized trajectories).
        signal: the prior standard deviation ``sigma`` of the reward of a trajectory.
        n_features: ``D``, random Fourier features (even).
        seed: seed of the frequencies.
        reference_size: trajectories of the source that give the standardization.
        linear: the prior scale of a linear part added to the GP (0: none), about the
            prior standard deviation of a trajectory's reward under it; it adds ``d``
            features to ``z`` (see :mod:`dempref.rewards.gp.features`).
    """

    kernel: str = "rbf"
    lengthscale: float | tuple[float, ...] | str = MEDIAN
    signal: float = 1.0
    n_features: int = 200
    seed: int = 0
    reference_size: int = 2_000
    linear: float = 0.0

    name: ClassVar[str] = "gp"
    title: ClassVar[str] = "a GP reward"
    linear_in_features: ClassVar[bool] = False
    learnable: ClassVar[tuple[str, ...]] = ("beta_demo",)
    demo_likelihoods: ClassVar[tuple[str, ...]] = ("inclusive", "normalized")
    costs: ClassVar[tuple[str, ...]] = ("constant",)
    refused_batch_methods: ClassVar[tuple[str, ...]] = ("boundary-medoids",)
    continuous_queries: ClassVar[bool] = False
    spec_fields: ClassVar[tuple[str, ...]] = (
        "gp_kernel",
        "gp_features",
        "gp_lengthscale",
        "gp_signal",
        "gp_seed",
        "gp_linear",
    )
    sampler_defaults: ClassVar[SamplerSettings] = GP_SAMPLER
    # Why it refuses what its capabilities leave out: the specification's messages.
    refusals: ClassVar[dict[str, str]] = {
        "learnable": "a GP reward's belief does not learn the answers' delta or beta",
        "demo_likelihoods": "a GP reward weighs demonstrations by a likelihood over a "
        "trajectory set",
        "costs": "a GP reward supports only a constant query cost (the search scores z(Phi), "
        "not Phi)",
        "refused_batch_methods": "boundary-medoids needs the convex hull of the queries' "
        "feature differences, which a GP reward's z-space cannot afford",
    }

    def __post_init__(self) -> None:
        check_choice("kernel", self.kernel, KERNELS)
        if isinstance(self.lengthscale, str):
            check_choice("lengthscale", self.lengthscale, (MEDIAN,))
        else:
            scale = np.asarray(self.lengthscale, dtype=np.float64)
            check_lengthscale(scale, scale.size if scale.ndim else 1)
        if not np.isfinite(self.signal) or self.signal <= 0:
            raise InputError(f"`signal` must be a finite number > 0; got {self.signal!r}.")
        check_positive_int("n_features", self.n_features, minimum=2)
        if self.n_features % 2:
            raise InputError(f"`n_features` must be even; got {self.n_features}.")
        check_positive_int("seed", self.seed, minimum=0)
        check_positive_int("reference_size", self.reference_size, minimum=2)
        if not np.isfinite(self.linear) or self.linear < 0:
            raise InputError(f"`linear` must be a finite number >= 0; got {self.linear!r}.")

    @classmethod
    def from_spec(cls, spec: Any) -> GPReward:
        """The GP reward of a :class:`~dempref.learner_spec.LearnerSpec`'s ``gp_*`` fields."""
        return cls(
            kernel=spec.gp_kernel,
            lengthscale=spec.gp_lengthscale,
            signal=float(spec.gp_signal),
            n_features=spec.gp_features,
            seed=spec.gp_seed,
            linear=float(spec.gp_linear),
        )

    def spec_values(self) -> dict[str, Any]:
        """The :class:`~dempref.learner_spec.LearnerSpec` fields that describe it (the
        inverse of :meth:`from_spec`; ``reference_size`` has no field)."""
        return {
            "gp_kernel": self.kernel,
            "gp_lengthscale": self.lengthscale,
            "gp_signal": self.signal,
            "gp_features": self.n_features,
            "gp_seed": self.seed,
            "gp_linear": self.linear,
        }

    @classmethod
    def default_chains(cls, n_samples: int) -> int:
        """One chain per sample (each warm-started from a previous sample)."""
        return n_samples

    def describe(self) -> str:
        """``"GP reward (rbf kernel, D = 200, ...)"``."""
        scale = self.lengthscale if isinstance(self.lengthscale, str) else f"{self.lengthscale}"
        return (
            f"GP reward ({self.kernel} kernel, D = {self.n_features}, lengthscale {scale}, "
            f"signal {self.signal:g}" + (f", linear part {self.linear:g})" if self.linear else ")")
        )

    def fit(self, trajectories: Any) -> RandomFeatures:
        """The random features standardized on ``trajectories`` ``(N, d)``."""
        return RandomFeatures.fit(
            trajectories,
            kernel=self.kernel,
            lengthscale=self.lengthscale,
            signal=self.signal,
            n_features=self.n_features,
            linear=self.linear,
            rng=self.seed,
        )

    def bind(self, source: Any) -> BoundGPReward:
        """This reward fitted to a discrete query source's trajectories."""
        reference = source.reference_trajectories(self.reference_size, rng=REFERENCE_SEED)
        features = self.fit(reference)
        return BoundGPReward(self, features, FeatureMappedQueries(source, features))

    def to_dict(self) -> dict[str, Any]:
        """The description as JSON-ready data."""
        out = asdict(self)
        if isinstance(self.lengthscale, tuple):
            out["lengthscale"] = list(self.lengthscale)
        return out


@dataclass(frozen=True, eq=False)
class BoundGPReward:
    """A :class:`GPReward` fitted to a query source: what a learner uses.

    Attributes:
        spec: the description.
        features: the map ``z``.
        source: the query source in ``z``-space.
    """

    spec: GPReward
    features: RandomFeatures
    source: FeatureMappedQueries

    @property
    def d(self) -> int:
        """Dimension ``D`` of the belief's weights."""
        return self.features.n_features

    @property
    def sampler(self) -> SamplerSettings:
        """Default sampler settings of the belief."""
        return GP_SAMPLER

    def map(self, features: Any) -> np.ndarray:
        """``z`` ``(..., D)`` of trajectory features ``(..., d)``."""
        return self.features(features)

    def belief(self, choice: ChoiceModel, **options: Any) -> GaussianBelief:
        """The prior belief (``options`` as for :class:`~dempref.core.belief.Belief`, on ``z``)."""
        return GaussianBelief(self.d, choice, **options)

    def rewards(self, samples: BeliefSamples | np.ndarray, features: Any) -> np.ndarray:
        """Rewards ``(M, N)`` of trajectories ``(N, d)`` under each sample of ``v``."""
        weights = getattr(samples, "weights", samples)
        return np.asarray(weights) @ self.map(features).T

    def linear_weights(
        self, samples: BeliefSamples | np.ndarray, trajectories: Any = None
    ) -> np.ndarray:
        """Each sample's least-squares linear fit ``(M, d)`` over ``trajectories``
        ``(N, d)`` (default: :data:`~dempref.rewards.base.FIT_SIZE` trajectories of the
        source, seed :data:`~dempref.rewards.base.NORMALIZER_SEED`)
        (:func:`dempref.core.metrics.linear_fits`)."""
        if trajectories is None:
            trajectories = self.source.source.reference_trajectories(FIT_SIZE, rng=NORMALIZER_SEED)
        weights = np.asarray(getattr(samples, "weights", samples))
        return linear_fits(weights @ np.atleast_2d(self.map(trajectories)).T, trajectories)
