"""Nonlinear rewards: a Gaussian-process reward learned by DemPref.

The reward of a trajectory is ``f(xi) = v . z(Phi(xi))`` with random Fourier
features ``z`` of a stationary kernel over standardized features and a Gaussian
prior ``v ~ N(0, I)`` (a weight-space approximation of the GP prior, exact as the
number of features grows). The choice models, acquisitions, query search and
optimal stopping of the linear learner apply unchanged on ``z``-features.

Modules, in the order of the data flow:

- :mod:`dempref.rewards.gp.kernels`: exact kernels and their spectral densities;
- :mod:`dempref.rewards.gp.features`: the random features ``z`` (:class:`RandomFeatures`);
- :mod:`dempref.rewards.gp.source`: a query set seen in ``z``-space, chunk by chunk;
- :mod:`dempref.rewards.gp.sampler`: elliptical slice sampling (and the random-walk baseline);
- :mod:`dempref.rewards.gp.belief`: the Gaussian-prior belief (:class:`GaussianBelief`);
- :mod:`dempref.rewards.gp.reward`: :class:`GPReward`, the reward a learner learns when built by
  :meth:`dempref.learner.Learner.from_spec` from ``LearnerSpec(reward="gp")``;
- :mod:`dempref.rewards.gp.partial_dependence`: the learned reward along one or two features;
- :mod:`dempref.bench.gp`: ``dempref bench --reward gp``.
"""

from dempref.rewards.gp.belief import GP_SAMPLER, GaussianBelief
from dempref.rewards.gp.features import RandomFeatures
from dempref.rewards.gp.reward import BoundGPReward, GPReward
from dempref.rewards.gp.source import FeatureMappedQueries

__all__ = [
    "GP_SAMPLER",
    "BoundGPReward",
    "FeatureMappedQueries",
    "GPReward",
    "GaussianBelief",
    "RandomFeatures",
]
