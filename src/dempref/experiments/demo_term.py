"""The demonstration term against the paper's, for noisy users with random weights.

Every user has random true weights (uniform on the sphere) and gives one demonstration
(optimized under their weights; on Tosser, whose trajectory optimization simulates
physics, their best trajectory of the query set), then answers 25 weak queries chosen
by information gain. The sweep's ``beta`` is the users' rationality and the learner's
model of their answers (``--beta 1``, the paper's choice model; ``--beta 5``: five times
less noisy).

Learners differ only in the demonstration term:

- the paper's form, ``beta_D = 1`` (its default here);
- the normalized likelihood over the ``S`` of 1,000 trajectories of the set,
  ``beta_D = 5``;
- the inclusive likelihood (the demonstration is one choice among ``S`` and itself),
  ``beta_D = 5``;
- the inclusive likelihood with ``beta_D`` learned jointly with ``w`` (uniform on
  ``[0, 10]``);
- no demonstration.

The rule that chooses the library's default demonstration term (:func:`decision`):
a candidate is *worse than the paper's form* in a domain at query ``q`` when a
one-sided paired t-test over the users (the same users under both) gives p < 0.05,
uncorrected, for "the paper's form has the higher alignment". A candidate passes
when it is worse at none of queries 0, 5, 10 and 25 in any domain. The default is the
first candidate that passes in the order declared before this sweep was run:
:data:`CANDIDATES`. Each row also records the sampler's effective sample size and
acceptance rate, and for a learned ``beta_D`` its posterior mean.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from dempref.experiments.common import (
    learner_spec,
    make_row,
    make_user,
    query_set_for,
    run_seeds,
)
from dempref.experiments.results import Table
from dempref.experiments.spec import RunSpec, Settings
from dempref.experiments.verdicts import compare
from dempref.learner import make_learner
from dempref.metrics import alignment

NAME = "demo-term"
TITLE = "The demonstration term, noisy users with random weights"
DOMAINS = ("driver", "lunar_lander", "fetch", "lds", "tosser")
DEFAULT_QUERIES = 25
DEFAULT_RUNS = 16
CHECKPOINTS = (0, 5, 10, 25)
ALPHA = 0.05
REWARDS = ("linear",)
REWARD_NOTE = "the paper's demonstration term it compares with is for linear rewards"

DEMO_SOURCE = {"tosser": "best-in-set"}
"""Where a domain's demonstrations come from when not optimized (``"optimize"``)."""

PAPER = "paper form, beta_D 1"
NORMALIZED = "normalized, beta_D 5"
INCLUSIVE = "inclusive, beta_D 5"
LEARNED = "inclusive, learned beta_D"
NO_DEMO = "no demonstration"

CANDIDATES = (LEARNED, INCLUSIVE)
"""The candidates for the default, in the order of preference declared before the sweep:
a learned ``beta_D`` first (it needs no assumption on how rational a demonstrator is),
then a fixed one. If neither passes, the paper's form is the default."""


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    return {
        PAPER: {"demo_likelihood": "paper", "beta_demo": 1.0},
        NORMALIZED: {"demo_likelihood": "normalized", "beta_demo": 5.0},
        INCLUSIVE: {"demo_likelihood": "inclusive", "beta_demo": 5.0},
        LEARNED: {"demo_likelihood": "inclusive", "learn": ("beta_demo",)},
        NO_DEMO: {"demo_likelihood": "inclusive", "n_demos": 0},
    }


def run(spec: RunSpec, settings: Settings) -> list[dict[str, Any]]:
    """Teach the run's user one demonstration and ``n_queries`` weak queries, recording the
    sampler's diagnostics (and a learned ``beta_D``) after every update."""
    options = spec.option_dict
    n_demos = int(options.pop("n_demos", 1))
    learning = learner_spec(settings, acquisition="information", query="weak", **options)
    query_set = query_set_for(spec.domain, settings)
    user = make_user(
        spec,
        settings,
        query_set,
        learning,
        n_demos=n_demos,
        demo_source=DEMO_SOURCE.get(spec.domain, "optimize"),
    )
    learner = make_learner(
        learning,
        query_set,
        np.random.default_rng(run_seeds(spec, settings).learner),
        demonstrations=user.demonstrations,
    )
    person = user.person

    def diagnostics() -> dict[str, Any]:
        samples = learner.samples
        learned = samples.beta_demo
        return {
            "ess": float(samples.ess),
            "acceptance": float(samples.acceptance_rate),
            "beta_demo_mean": "" if learned is None else float(np.mean(learned)),
        }

    rows = [
        make_row(spec, 0, alignment=alignment(person.weights, learner.samples), **diagnostics())
    ]
    start = time.perf_counter()
    for record in learner.iterate(person, max_queries=spec.n_queries, stopping=False):
        features = query_set.query(record.index)
        rows.append(
            make_row(
                spec,
                record.number,
                query_index=int(record.index),
                alignment=alignment(person.weights, learner.samples),
                answer=record.answer,
                wrong=int(person.is_wrong(features, record.answer)),
                about_equal=int(record.answer == person.choice.about_equal),
                objective=record.objective,
                cost=record.cost,
                seconds=time.perf_counter() - start,
                **diagnostics(),
            )
        )
        start = time.perf_counter()
    return rows


def worse_cells(table: Table, domain: str, candidate: str) -> list[dict[str, Any]]:
    """The candidate against the paper's form at each checkpoint of ``domain``: mean paired
    difference, the one-sided p of "the paper's form is higher", and whether that is
    significant (``worse``)."""
    ours, paper = table.curves(domain, candidate), table.curves(domain, PAPER)
    cells = []
    for q in CHECKPOINTS:
        if not ours.size or q >= min(ours.shape[1], paper.shape[1]):
            continue
        c = compare(ours[:, q], paper[:, q])
        cells.append(
            {"query": q, "difference": c.difference, "p": c.p_less, "worse": c.p_less < ALPHA}
        )
    return cells


def decision(table: Table) -> tuple[str, dict[str, bool]]:
    """The default by the rule: the first of :data:`CANDIDATES` worse than the paper's form
    at no checkpoint of any domain (else the paper's form); and whether each passed."""
    passed = {
        c: all(not cell["worse"] for d in table.domains for cell in worse_cells(table, d, c))
        and all(worse_cells(table, d, c) for d in table.domains)
        for c in CANDIDATES
    }
    chosen = next((c for c in CANDIDATES if passed[c]), PAPER)
    return chosen, passed


def _mean(table: Table, domain: str, variant: str, column: str) -> float:
    values = table.curves(domain, variant, column)
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else float("nan")


def tables(table: Table) -> str:
    lines = [
        "## Against the paper's form",
        "",
        "Mean paired difference in alignment (candidate minus the paper's form) and the "
        'one-sided paired t-test p of "the paper\'s form is higher", uncorrected; '
        "**worse** marks p < 0.05.",
        "",
        "| domain | candidate | " + " | ".join(f"q{q}" for q in CHECKPOINTS) + " |",
        "|---|---|" + "---|" * len(CHECKPOINTS),
    ]
    for domain in table.domains:
        for candidate in (*CANDIDATES, NORMALIZED):
            cells = worse_cells(table, domain, candidate)
            if not cells:
                continue
            text = [
                f"{c['difference']:+.3f} (p {c['p']:.2g})" + (" **worse**" if c["worse"] else "")
                for c in cells
            ]
            lines.append(f"| {domain} | {candidate} | " + " | ".join(text) + " |")
    chosen, passed = decision(table)
    lines += [
        "",
        "Passes (worse at no checkpoint of any domain): "
        + ", ".join(f"{c}: {'yes' if ok else 'no'}" for c, ok in passed.items())
        + f". **The rule chooses: {chosen}.**",
        "",
        "## The sampler",
        "",
        "Mean over every update of every run: effective sample size (of 100 samples) and "
        "acceptance rate; for a learned beta_D, its posterior mean.",
        "",
        "| domain | variant | ESS | acceptance | learned beta_D |",
        "|---|---|---|---|---|",
    ]
    for domain in table.domains:
        for variant in table.variants:
            ess = _mean(table, domain, variant, "ess")
            if not np.isfinite(ess):
                continue
            beta = _mean(table, domain, variant, "beta_demo_mean")
            lines.append(
                f"| {domain} | {variant} | {ess:.0f} | "
                f"{_mean(table, domain, variant, 'acceptance'):.2f} | "
                + (f"{beta:.2f}" if np.isfinite(beta) else "")
                + " |"
            )
    return "\n".join(lines)
