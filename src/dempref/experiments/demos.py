"""H1/H2: initializing the belief with demonstrations (paper sec. 7.1).

``|D|`` in {0, 1, 3} demonstrations, then preference queries, under three protocols
(:mod:`dempref.experiments.protocols`):

- ``authors``: the authors' DemPref code as it ran: a noiseless user, the hinge
  likelihood with 5 inside, ``beta_D = 0.1`` in the paper's unnormalized term, their
  feature maps (sums over time), their demonstrations (one MPC demonstration on Driver,
  copied; an open-loop optimization on Lunar Lander; one recorded demonstration on
  Fetch), their query generation (Driver: a continuous optimization of their
  volume-removal objective; Lunar Lander and Fetch: uniformly random controls, since
  their objective is identically zero there), 8 runs of 50 queries;
- ``paper``: what the paper's text says: a softmax user and learner (``beta = 1``),
  volume removal over strict queries, ``beta_D = 0.02`` in the paper's term, optimized
  demonstrations, 8 runs of 25 queries;
- ``ours``: DemPref at full strength on noisier users with random weights: information
  gain over weak queries, the library's default demonstration term (inclusive, with a
  learned ``beta_D``), 30 users.

Under ``ours`` a prior-only sweep of ``beta_D`` for both likelihoods shows how
informative one or three demonstrations are before any query. The report sets each
protocol's alignment at queries 0 / 5 / 10 / 25 beside the authors' saved runs.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from dempref.experiments.base import runs_of, variants_of
from dempref.experiments.plots import alignment_figure
from dempref.experiments.protocols import DP, OURS, PAPER, Protocol, Scale, Source
from dempref.experiments.results import Finding, Table, better_findings
from dempref.experiments.spec import RunSpec, Settings

NAME = "demos"
TITLE = "Initializing with demonstrations (H1, H2)"
DOMAINS = ("driver", "lunar_lander", "fetch")
DEFAULT_QUERIES = 40
DEFAULT_RUNS = 30
PAPER_RUNS = 30
DEMOS = (0, 1, 3)

PROTOCOLS = {
    "authors": Protocol(
        "authors",
        "the demonstrations experiment as the authors' DemPref code ran it.",
        settings={
            "user_beta": math.inf,
            "beta": 5.0,
            "demo_likelihood": "paper",
            "beta_demo": 0.1,
            "domain_features": "paper",
        },
        options={
            "query": "strict-hinge",
            "acquisition": "volume",
            "fixed_weights": True,
            "demo_source": "authors",
            "query_source": "authors",
        },
        scale=Scale(runs=8, queries=50, paper_runs=8),
        table=(
            Source(
                "simulated user",
                "noiseless: always the option of higher true reward",
                f"{DP}: every saved run's human type is `opt`",
            ),
            Source(
                "true weights",
                "Driver (0.5, -0.2, 0.2, -0.7), Lunar Lander "
                "(-0.4, 0.4, -0.2, -0.7), Fetch (-0.9, -0.3, 0.6)",
                f"{DP}: the saved run configurations",
            ),
            Source(
                "learner's likelihood",
                "hinge, log L = min(0, 5 (Φ_chosen − Φ_other)·w)",
                f"{DP}: `sampling.py`, update `approx`, β_pref = 5",
            ),
            Source(
                "demonstration term",
                "β_D w·Φ_D (unnormalized), β_D = 0.1",
                f"{DP}: `main_experiment.py` (the paper says 0.02)",
            ),
            Source(
                "features", "the authors' maps (sums over time on Driver)", f"{DP}: `domain.py`"
            ),
            Source(
                "demonstrations",
                "Driver: one MPC demonstration (horizon 5, the other "
                "car frozen), copied; Lunar Lander: open-loop optimization, 100 restarts; "
                "Fetch: the recorded demonstration's features",
                f"{DP}",
            ),
            Source(
                "queries",
                "Driver: continuous optimization of their volume-removal "
                "objective; Lunar Lander, Fetch: uniformly random controls",
                f"{DP}: `query_generation.py`",
            ),
            Source(
                "runs",
                "8 per domain and number of demonstrations, 50 queries (their figures show 25)",
                f"{DP}: saved runs",
            ),
            Source(
                "sampler",
                "our Metropolis–Hastings on the same posterior (100 samples, one per chain)",
                f"{OURS}: theirs drew 50,000 adaptive-Metropolis samples",
            ),
        ),
        quirks=(
            "The user never errs, while the paper describes a softmax user.",
            "The learner's likelihood is a hinge with 5 inside, not the paper's softmax.",
            "β_D is 0.1, not the paper's 0.02.",
            "Driver's 3 demonstrations are three copies of one deterministic MPC "
            "demonstration; Fetch's 3 demonstrations are its single recorded one.",
            "On Lunar Lander and Fetch the volume-removal objective of their query "
            "generator is identically zero, so their queries were uniformly random.",
            "Driver's demonstrations are 50 steps from a fixed start, its queries 10 steps "
            "from optimized starts of both cars; features are sums, so a demonstration's "
            "are about five times a query option's.",
        ),
    ),
    "paper": Protocol(
        "paper",
        "the demonstrations experiment as the paper's text describes it.",
        settings={"beta": 1.0, "demo_likelihood": "paper", "beta_demo": 0.02},
        options={
            "query": "strict",
            "acquisition": "volume",
            "fixed_weights": True,
            "demo_source": "optimize",
        },
        scale=Scale.fitted(runs=8, queries=25, paper_runs=8),
        table=(
            Source("simulated user", "softmax, β = 1 (P ∝ exp(R))", f"{PAPER}, eq. (1)"),
            Source("true weights", "the hand-tuned weights of each domain", PAPER),
            Source("learner", "strict queries by volume removal, the same softmax", PAPER),
            Source("demonstration term", "β_D w·Φ_D, β_D = 0.02", f"{PAPER} (footnote)"),
            Source("features", "our feature maps, which follow the paper's descriptions", OURS),
            Source("demonstrations", "trajectory optimization of w*·Φ", PAPER),
            Source(
                "queries",
                "the best of a discrete set of random queries (the paper "
                "synthesizes each query continuously)",
                OURS,
            ),
            Source("runs", "8 per domain and number of demonstrations, 25 queries", PAPER),
        ),
    ),
    "ours": Protocol(
        "ours",
        "DemPref at full strength on noisy users with random weights.",
        settings={"beta": 1.0, "demo_likelihood": "inclusive"},
        options={
            "query": "weak",
            "acquisition": "information",
            "demo_source": "optimize",
        },
        scale=Scale.fitted(runs=30, queries=25, paper_runs=30),
        table=(
            Source(
                "simulated user",
                "weak answers (About Equal), β = 1, δ = 1",
                f"{PAPER}: its choice models",
            ),
            Source("true weights", "uniform on the unit sphere", OURS),
            Source("learner", "information gain over weak queries, the same model", OURS),
            Source(
                "demonstration term",
                "inclusive over 1,000 trajectories of the query set, β_D learned jointly "
                "with w (the library's default)",
                OURS,
            ),
            Source("demonstrations", "trajectory optimization of w*·Φ", PAPER),
            Source("runs", "30 users, 25 queries", OURS),
        ),
    ),
}
"""The protocols of this experiment, with every setting's source."""

LEARNERS = {
    "IG, normalized": {"acquisition": "information", "demo_likelihood": "normalized"},
    "VR, paper": {"acquisition": "volume", "demo_likelihood": "paper"},
}
"""The two learners of a custom sweep: DemPref at full strength, and the paper's protocol."""

MAIN = "IG, normalized"
SWEEP = {"normalized": (1.0, 5.0, 20.0, 100.0), "paper": (0.02, 0.1, 0.2, 1.0, 5.0)}
"""``beta_D`` values of the prior-only sweep, per likelihood."""

AUTHORS = {
    "driver": {
        0: (-0.004, 0.656, 0.825, 0.929),
        1: (0.741, 0.866, 0.937, 0.973),
        3: (0.856, 0.903, 0.920, 0.947),
    },
    "lunar_lander": {
        0: (-0.004, 0.528, 0.608, 0.686),
        1: (0.486, 0.656, 0.735, 0.790),
        3: (0.785, 0.811, 0.828, 0.870),
    },
    "fetch": {
        0: (-0.002, 0.509, 0.741, 0.853),
        1: (0.408, 0.767, 0.823, 0.886),
        3: (0.405, 0.622, 0.714, 0.879),
    },
}
"""The authors' saved runs (8 runs each): mean alignment at :data:`AUTHORS_QUERIES`."""
AUTHORS_QUERIES = (0, 5, 10, 25)
PAPER_MATCH = {"driver": (10, 30), "lunar_lander": (10, 35), "fetch": (10, 20)}
"""(queries of the 1-demo learner, queries the 0-demo learner needed) in the paper."""


def label(n_demos: int, learner: str | None = None) -> str:
    """The variant label of ``n_demos`` demonstrations (under ``learner`` in a custom
    sweep; a protocol's sweep has one learner)."""
    plural = "s" if n_demos != 1 else ""
    if learner is None:
        return f"{n_demos} demo{plural}"
    if n_demos == 0:
        return f"0 demos, {learner.split(',')[0]}"
    return f"{n_demos} demo{plural}, {learner}"


def _options(n_demos: int, learner: str, **extra: Any) -> dict[str, Any]:
    options = {"query": "strict", "fixed_weights": True, "n_demos": n_demos}
    options |= LEARNERS[learner]
    if n_demos == 0:
        options.pop("demo_likelihood")
    return options | extra


def variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    if protocol is not None:
        return {label(n): {"n_demos": n} for n in DEMOS}
    return {label(n, learner): _options(n, learner) for learner in LEARNERS for n in DEMOS}


def learners(protocol: str | None) -> list[str | None]:
    """The learners whose curves a sweep holds: one per protocol, two in a custom sweep."""
    return [None] if protocol is not None else list(LEARNERS)


def sweep_label(n_demos: int, likelihood: str, beta_demo: float) -> str:
    plural = "s" if n_demos != 1 else ""
    return f"{n_demos} demo{plural}, {likelihood}, beta_D={beta_demo:g} (prior only)"


def sweep_variants(protocol: str | None = None) -> dict[str, dict[str, Any]]:
    """The prior-only ``beta_D`` sweep (custom sweeps and ``ours``)."""
    if protocol not in (None, "ours"):
        return {}
    out = {}
    for likelihood, values in SWEEP.items():
        for beta_demo in values:
            for n in (1, 3):
                options = {"n_demos": n, "demo_likelihood": likelihood, "beta_demo": beta_demo}
                if protocol is None:
                    options |= {"query": "strict", "fixed_weights": True}
                out[sweep_label(n, likelihood, beta_demo)] = options
    return out


def plan(settings: Settings) -> list[RunSpec]:
    module = sys.modules[__name__]
    domains = settings.domains or DOMAINS
    n_queries = settings.queries or DEFAULT_QUERIES
    runs = runs_of(module, settings)
    shared = {}
    if settings.protocol is not None:
        shared = dict(PROTOCOLS[settings.protocol].options)
    groups = (
        (variants_of(module, settings), n_queries),
        ({k: shared | v for k, v in sweep_variants(settings.protocol).items()}, 0),
    )
    specs = []
    for domain in domains:
        for group, queries in groups:
            for name, options in group.items():
                specs += [
                    RunSpec(NAME, domain, name, r, queries, tuple(sorted(options.items())))
                    for r in range(runs)
                ]
    return specs


PLOTTED_QUERIES = 25
"""Queries of the paper's figures and of the verdicts (the authors' runs asked 50)."""


def _learners(table: Table) -> list[str | None]:
    """The learners a table holds: one under a protocol, the custom sweep's otherwise."""
    if label(1) in table.variants:
        return [None]
    return [learner for learner in LEARNERS if label(1, learner) in table.variants]


def _name(learner: str | None) -> str:
    return "this protocol's learner" if learner is None else learner


def figures(table: Table, out: Path) -> list[Path]:
    return [
        alignment_figure(
            table,
            out / f"demos-alignment-{(learner or 'protocol').split(',')[0].lower()}.png",
            title=f"{TITLE}: {_name(learner)} (black: the authors' 1-demo runs)",
            variants=[label(n, learner) for n in DEMOS],
            reference={d: (AUTHORS_QUERIES, AUTHORS[d][1]) for d in table.domains if d in AUTHORS},
        )
        for learner in _learners(table)
    ]


def queries_to_match(table: Table, domain: str, learner: str | None, at: int = 10) -> int | None:
    """Queries the 0-demo learner needs to reach the 1-demo learner's mean alignment at ``at``
    queries (``None`` if it never does within the run)."""
    one = np.nanmean(table.curves(domain, label(1, learner)), axis=0)
    zero = np.nanmean(table.curves(domain, label(0, learner)), axis=0)
    if len(one) <= at or not len(zero):
        return None
    reached = np.flatnonzero(zero >= one[at])
    return int(reached[0]) if reached.size else None


def like_for_like(table: Table, learner: str | None = None) -> list[dict[str, Any]]:
    """Each (domain, demonstrations, query) cell beside the authors' saved runs: our mean
    and standard error over runs, the difference, and whether it is within 2 s.e."""
    cells = []
    for domain in table.domains:
        for n in DEMOS:
            curves = table.curves(domain, label(n, learner))
            if domain not in AUTHORS or not curves.size:
                continue
            mean = np.nanmean(curves, axis=0)
            error = np.nanstd(curves, axis=0, ddof=1) / np.sqrt(len(curves))
            for q, theirs in zip(AUTHORS_QUERIES, AUTHORS[domain][n], strict=True):
                if q >= len(mean):
                    continue
                difference = float(mean[q] - theirs)
                cells.append(
                    {
                        "domain": domain,
                        "demos": n,
                        "query": q,
                        "authors": theirs,
                        "mean": float(mean[q]),
                        "se": float(error[q]),
                        "difference": difference,
                        "within_2se": bool(abs(difference) <= 2 * error[q]),
                        "runs": len(curves),
                    }
                )
    return cells


def summary_extra(table: Table) -> dict[str, Any]:
    """What ``summary.json`` adds: the cells beside the authors' saved runs."""
    return {
        "like_for_like": like_for_like(table, _learners(table)[0] if _learners(table) else None)
    }


def like_for_like_table(table: Table, learner: str | None = None) -> list[str]:
    """Markdown lines of :func:`like_for_like`."""
    lines = [
        "| domain | demos | query | authors' saved runs | here (mean ± s.e.) | difference "
        "| within 2 s.e. |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in like_for_like(table, learner):
        lines.append(
            f"| {c['domain']} | {c['demos']} | {c['query']} | {c['authors']:.3f} | "
            f"{c['mean']:.3f} ± {c['se']:.3f} | {c['difference']:+.3f} | "
            f"{'yes' if c['within_2se'] else 'no'} |"
        )
    return lines


def tables(table: Table) -> str:
    lines = []
    for learner in _learners(table):
        lines += [
            f"## Against the authors' saved runs ({_name(learner)})",
            "",
            "Mean alignment at queries 0 / 5 / 10 / 25 beside the authors' 8 saved runs; the "
            "standard error is over our runs (the authors' is not known from their means).",
            "",
            *like_for_like_table(table, learner),
            "",
        ]
    lines += [
        "## Queries the 0-demo learner needs to match 1 demo at 10 queries",
        "",
        "| domain | learner | measured | paper |",
        "|---|---|---|---|",
    ]
    for domain in table.domains:
        for learner in _learners(table):
            curves = table.curves(domain, label(0, learner))
            if not curves.size:
                continue
            found = queries_to_match(table, domain, learner)
            shown = str(found) if found is not None else f"more than {curves.shape[1] - 1}"
            paper = PAPER_MATCH.get(domain, ("", ""))[1]
            lines.append(f"| {domain} | {_name(learner)} | {shown} | {paper} |")
    for n in (1, 3):
        rows = []
        for domain in table.domains:
            for likelihood, values in SWEEP.items():
                cells = []
                for beta_demo in values:
                    curves = table.curves(domain, sweep_label(n, likelihood, beta_demo))
                    if curves.size:
                        cells.append(f"{beta_demo:g}: {np.nanmean(curves[:, 0]):.2f}")
                if cells:
                    authors = AUTHORS.get(domain, {}).get(n, ("",))[0]
                    rows.append(
                        f"| {domain} | {likelihood} | " + ", ".join(cells) + f" | {authors} |"
                    )
        if rows:
            lines += [
                "",
                f"## beta_D sweep: alignment before any query with {n} demonstration"
                + ("s" if n != 1 else ""),
                "",
                "| domain | likelihood | alignment at each beta_D | authors |",
                "|---|---|---|---|",
                *rows,
            ]
    return "\n".join(lines)


def _first_queries(table: Table, domain: str, variant: str) -> np.ndarray:
    """Each run's mean alignment over queries 1..25 (the queries the paper plots)."""
    curves = table.curves(domain, variant)
    if not curves.size or curves.shape[1] < 2:
        return np.zeros(0)
    return np.nanmean(curves[:, 1 : PLOTTED_QUERIES + 1], axis=1)


def findings(table: Table) -> list[Finding]:
    out: list[Finding] = []
    claims = (
        ("H1", "one demonstration speeds up learning over none", 1, 0, None),
        ("H2", "three demonstrations speed up learning over one", 3, 1, None),
        ("H2'", "three demonstrations speed up learning over none", 3, 0, None),
        ("H2 (Fetch)", "on Fetch, three demonstrations do worse than one", 1, 3, ["fetch"]),
    )
    for learner in _learners(table):
        suffix = f" ({learner})" if learner else ""
        for hypothesis, claim, a, b, domains in claims:
            if domains and not set(domains) & set(table.domains):
                continue
            out += better_findings(
                table,
                hypothesis,
                claim + suffix,
                label(a, learner),
                label(b, learner),
                domains,
                measure=_first_queries,
                what=f"mean alignment over queries 1..{PLOTTED_QUERIES}",
            )
    return out
