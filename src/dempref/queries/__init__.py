"""Queries: query sets of trajectory pairs, tuples of more options, batches, continuous
queries over a domain's controls, and the generation of trajectories.

``from dempref.queries import QuerySet`` is :class:`dempref.queries.sets.QuerySet`."""

from dempref.queries.sets import DEFAULT_MAX_PAIRS, QuerySet, QuerySource, trajectory_pairs

__all__ = ["DEFAULT_MAX_PAIRS", "QuerySet", "QuerySource", "trajectory_pairs"]
