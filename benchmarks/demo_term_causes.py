"""What limits the demonstration term: simulated users taught one demonstration, then weak
information-gain queries, under candidate demonstration terms and samplers.

Each user ``s`` is the user of ``dempref simulate --seed s`` (true weights, answers and
demonstration from the same seeds); every variant of a run teaches the same users, so
comparisons are paired. Per run it records the alignment after each query, the sampler's
effective sample size and acceptance rate, the alignment of the samples' mean direction,
a learned beta_D's posterior mean, and with ``--gold Q1,Q2`` the alignment of a long,
many-chain, cold-started sampler on the same belief at those queries (is the learner's
sampler the limit?).

Variants (``--variants``, comma-separated; modifiers after ``+``):

- ``paperB``: the paper's form with beta_D = B; ``normB``: normalized over the set, beta_D B;
  ``incB``: inclusive (the demonstration among the set's alternatives), beta_D B;
- ``mixE-B``: normalized with beta_D B, mixed with weight E with an "uninformative
  demonstration" (uniform over the set);
- ``lbdM``: normalized, beta_D learned, uniform on [0, M]; ``lbdincM``: the same inclusive;
  ``lbdexpA``: normalized, beta_D learned with an exponential prior of mean A;
- ``nodemo``: the demonstration is not used;
- modifiers: ``+inc`` (inclusive), ``+gold`` / ``+chains100`` / ``+long`` (samplers: 100
  chains and 1,000 burn-in steps; 100 chains; thinning 40), ``+lbB`` (the learner assumes
  answers of rationality B instead of the user's), ``+nN`` (a set of N trajectories),
  ``+lbdM`` (a learned beta_D's prior bound).

Demonstrations (``--demo-source``): ``optimize`` (under the true weights), ``best-in-set``,
or ``galleryK``: the user picks one of K random trajectories of the set by their own choice
model (the app's gallery). The terms are written out here, in float64, as they were
measured; the library's inclusive term (``dempref.core.belief``) computes the same.

    python benchmarks/demo_term_causes.py --domain driver --users 0-15 \\
        --variants paper1,norm5,inc5,lbdinc10 --queries 25 --user-beta 1 --out runs.jsonl
    python benchmarks/demo_term_causes.py --summary runs.jsonl --ref paper1
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from dempref.core.belief import Belief, BeliefSamples, SamplerSettings
from dempref.core.choice import Weak, answered_log_likelihood
from dempref.core.metrics import alignment
from dempref.learner import NORMALIZER_SEED, Learner
from dempref.learner_spec import LearnerSpec
from dempref.queries.generation import cached_query_set
from dempref.runs import SeedTree, demonstrations, simulated_user
from dempref.util.diagnostics import effective_sample_size
from dempref.util.seeding import unit_ball

CHECKPOINTS = (0, 5, 10, 25)


@dataclass(frozen=True, eq=False)
class CandidateBelief(Belief):
    """A belief with the candidate demonstration terms (a fixed or learned beta_D).

    include: the demonstration joins the set it is compared with.
    eps: weight of a uniform "the demonstration is uninformative" component.
    learn_bd: beta_D sampled jointly with w (prior uniform on [0, bd_max], or
        exponential of mean bd_mean with ``bd_prior="exp"``).
    """

    include: bool = False
    eps: float = 0.0
    learn_bd: bool = False
    bd_max: float = 10.0
    bd_prior: str = "uniform"
    bd_mean: float = 1.0

    @property
    def n_dim(self) -> int:
        return self.d + len(self.learn) + (1 if self.learn_bd else 0)

    def _split(self, state: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        weights = state[:, : self.d]
        return weights, {name: state[:, self.d + i] for i, name in enumerate(self.learn)}

    def log_posterior(self, state: np.ndarray) -> np.ndarray:
        weights, params = self._split(state)
        inside = np.einsum("cd,cd->c", weights, weights) <= 1.0
        for name, values in params.items():
            inside &= (values >= 0) & (values <= self.prior_upper(name))
        beta_demo = state[:, -1] if self.learn_bd else None
        if beta_demo is not None:
            inside &= (beta_demo >= 0) & (beta_demo <= self.bd_max)
        out = np.full(len(state), -np.inf)
        if not inside.any():
            return out
        w = weights[inside]
        b = None if beta_demo is None else beta_demo[inside]
        total = self._demo_term(w, b)
        if b is not None and self.bd_prior == "exp":
            total = total - b / self.bd_mean
        if self.n_answers:
            total = total + answered_log_likelihood(
                self.choice,
                w,
                self.queries,
                self.answers,
                differences=self._differences,
                **{k: v[inside] for k, v in params.items()},
            )
        out[inside] = total
        return out

    def _demo_term(self, w: np.ndarray, b: np.ndarray | None) -> np.ndarray:
        if not len(self.demonstrations):
            return np.zeros(len(w))
        beta = np.full(len(w), self.beta_demo) if b is None else b
        if self.demo_normalizer is None:  # the paper's form
            return beta * (w @ self.demonstrations.sum(axis=0))
        set_rewards = (beta[:, None] * w) @ self.demo_normalizer.T
        total = np.zeros(len(w))
        for phi in self.demonstrations:
            reward = beta * (w @ phi)
            options = (
                np.concatenate([set_rewards, reward[:, None]], axis=1)
                if self.include
                else set_rewards
            )
            top = options.max(axis=1)
            log_p = reward - top - np.log(np.exp(options - top[:, None]).sum(axis=1))
            if self.eps > 0:
                uniform = np.log(self.eps / options.shape[1])
                log_p = np.logaddexp(np.log1p(-self.eps) + log_p, uniform)
            total += log_p
        return total

    def sample(
        self,
        settings: SamplerSettings | None = None,
        *,
        rng: Any = None,
        init: Any = None,
    ) -> BeliefSamples:
        """Random-walk Metropolis–Hastings as :meth:`Belief.sample`, over (w, beta_D)."""
        settings = settings or SamplerSettings()
        generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        chains = settings.n_chains
        state = self._start(chains, init, generator)
        log_p = self.log_posterior(state)
        scale = np.full(self.n_dim, settings.proposal_scale)
        for i, name in enumerate(self.learn):
            scale[self.d + i] *= self.prior_upper(name) / 2
        if self.learn_bd:
            scale[-1] *= self.bd_max / 2
        n_steps = settings.burn_in + settings.thin * (settings.n_samples // chains)
        noise = generator.standard_normal((n_steps, chains, self.n_dim))
        log_u = np.log(generator.random((n_steps, chains)))
        trace = np.empty((chains, n_steps - settings.burn_in, self.n_dim))
        accepted = window = 0
        for step in range(n_steps):
            proposal = state + noise[step] * scale
            log_p_new = self.log_posterior(proposal)
            accept = log_u[step] < log_p_new - log_p
            state = np.where(accept[:, None], proposal, state)
            log_p = np.where(accept, log_p_new, log_p)
            if step < settings.burn_in:
                window += int(accept.sum())
                if settings.adapt and (step + 1) % 25 == 0:
                    rate = window / (25 * chains)
                    scale *= np.exp(np.clip(2.0 * (rate - 0.3), -1.0, 1.0))
                    window = 0
            else:
                accepted += int(accept.sum())
                trace[:, step - settings.burn_in] = state
        kept = trace[:, settings.thin - 1 :: settings.thin].reshape(-1, self.n_dim)
        ess = min(effective_sample_size(trace[:, :, : self.d]), float(settings.n_samples))
        weights, params = self._split(kept)
        samples = BeliefSamples(
            weights=weights.copy(),
            delta=params.get("delta"),
            beta=params.get("beta"),
            beta_demo=kept[:, -1].copy() if self.learn_bd else None,
            acceptance_rate=accepted / ((n_steps - settings.burn_in) * chains),
            ess=float(ess),
        )
        return samples

    def _start(self, chains: int, init: Any, rng: np.random.Generator) -> np.ndarray:
        if init is None:
            state = np.empty((chains, self.n_dim))
            state[:, : self.d] = unit_ball(chains, self.d, rng=rng)
            for i, name in enumerate(self.learn):
                state[:, self.d + i] = rng.uniform(0, self.prior_upper(name), chains)
            if self.learn_bd:
                state[:, -1] = rng.uniform(0, self.bd_max, chains)
            return state
        columns = [init.weights]
        if self.learn_bd:
            learned = init.beta_demo
            columns.append(
                (learned if learned is not None else rng.uniform(0, self.bd_max, init.n_samples))[
                    :, None
                ]
            )
        full = np.concatenate(columns, axis=1)
        state = full[rng.choice(len(full), size=chains, replace=len(full) < chains)].copy()
        outside = ~np.isfinite(self.log_posterior(state))
        if outside.any():
            state[outside] = self._start(int(outside.sum()), None, rng)
        return state


def variant(name: str) -> dict[str, Any]:
    """The settings a variant's name describes (see the module's docstring)."""
    v: dict[str, Any] = {
        "likelihood": "normalized",
        "beta_demo": 5.0,
        "include": False,
        "eps": 0.0,
        "learn_bd": False,
        "bd_max": 10.0,
        "sampler": None,
        "learner_beta": None,
        "set_size": 1000,
        "bd_prior": "uniform",
        "bd_mean": 1.0,
    }
    head, *modifiers = name.split("+")
    if head.startswith("paper"):
        v.update(likelihood="paper", beta_demo=float(head[5:]))
    elif head.startswith("norm"):
        v.update(beta_demo=float(head[4:]))
    elif head.startswith("inc"):
        v.update(beta_demo=float(head[3:]), include=True)
    elif head.startswith("mix"):
        eps, beta = head[3:].split("-")
        v.update(eps=float(eps), beta_demo=float(beta))
    elif head.startswith("lbdexp"):
        v.update(learn_bd=True, bd_prior="exp", bd_mean=float(head[6:]), bd_max=50.0)
    elif head.startswith("lbdinc"):
        v.update(learn_bd=True, include=True, bd_max=float(head[6:]))
    elif head.startswith("lbd"):
        v.update(learn_bd=True, bd_max=float(head[3:]))
    elif head == "nodemo":
        v.update(likelihood="none")
    else:
        raise SystemExit(f"unknown variant {name!r}")
    samplers = {
        "gold": SamplerSettings(n_samples=100, n_chains=100, burn_in=1000, thin=1),
        "chains100": SamplerSettings(n_samples=100, n_chains=100, burn_in=300, thin=1),
        "long": SamplerSettings(n_samples=100, n_chains=25, burn_in=300, thin=40),
    }
    for modifier in modifiers:
        if modifier == "inc":
            v["include"] = True
        elif modifier in samplers:
            v["sampler"] = samplers[modifier]
        elif modifier.startswith("lbd"):
            v["bd_max"] = float(modifier[3:])
        elif modifier.startswith("lb"):
            v["learner_beta"] = float(modifier[2:])
        elif modifier.startswith("n"):
            v["set_size"] = int(modifier[1:])
        else:
            raise SystemExit(f"unknown modifier {modifier!r} of {name!r}")
    return v


_QUERY_SETS: dict[tuple[str, int], Any] = {}


def _query_set(domain: str, size: int) -> Any:
    if (domain, size) not in _QUERY_SETS:
        _QUERY_SETS[domain, size] = cached_query_set(domain, size, jobs=1)
    return _QUERY_SETS[domain, size]


def _demonstration(user: Any, source: str, query_set: Any, seeds: SeedTree, domain: str, beta):
    if source.startswith("gallery"):
        k = int(source[7:] or 6)
        trajectories = query_set.trajectory_features
        rng = np.random.default_rng(seeds.demonstrations)
        shown = rng.choice(len(trajectories), size=k, replace=False)
        logits = beta * (trajectories[shown] @ user.weights)
        p = np.exp(logits - logits.max())
        return trajectories[shown[rng.choice(k, p=p / p.sum())]][None]
    return demonstrations(
        user, 1, source=source, query_set=query_set, seed=seeds.demonstrations, domain=domain
    )


def run_one(
    domain: str,
    seed: int,
    name: str,
    n_queries: int,
    user_beta: float,
    demo_source: str,
    set_size: int,
    gold_at: tuple[int, ...] = (),
) -> dict[str, Any]:
    """One user taught under one variant; the curves of alignment and diagnostics."""
    v = variant(name)
    query_set = _query_set(domain, set_size)
    seeds = SeedTree.of_run(seed)
    user = simulated_user(LearnerSpec(beta=user_beta), query_set.d, seeds)
    demo = _demonstration(user, demo_source, query_set, seeds, domain, user_beta)
    beta = user_beta if v["learner_beta"] is None else v["learner_beta"]
    choice = Weak(beta=beta, delta=1.0)
    sampler = v["sampler"] or SamplerSettings()
    spec = LearnerSpec(
        choice="weak",
        beta=beta,
        delta=1.0,
        demo_likelihood="paper",
        n_samples=sampler.n_samples,
        n_chains=sampler.n_chains,
        burn_in=sampler.burn_in,
        thin=sampler.thin,
    )
    learner = Learner.from_spec(spec, query_set, rng=np.random.default_rng(seeds.learner))
    normalizer = None
    if v["likelihood"] == "normalized":
        normalizer = query_set.reference_trajectories(v["set_size"], rng=NORMALIZER_SEED)
    belief = CandidateBelief(
        query_set.d,
        choice,
        beta_demo=v["beta_demo"],
        demo_likelihood="paper" if v["likelihood"] in ("paper", "none") else "normalized",
        demo_normalizer=normalizer,
        include=v["include"],
        eps=v["eps"],
        learn_bd=v["learn_bd"],
        bd_max=v["bd_max"],
        bd_prior=v["bd_prior"],
        bd_mean=v["bd_mean"],
    )
    if v["likelihood"] != "none":
        belief = belief.with_demonstrations(demo)
    learner.belief = belief
    learner.samples = belief.sample(sampler, rng=learner.rng)
    w = user.weights / np.linalg.norm(user.weights)
    out: dict[str, Any] = {
        "domain": domain,
        "seed": seed,
        "variant": name,
        "alignment": [],
        "ess": [],
        "acc": [],
        "meancos": [],
        "bd_mean": [],
        "gold": [],
    }

    def record(q: int) -> None:
        s = learner.samples
        out["alignment"].append(alignment(w, s))
        out["ess"].append(s.ess)
        out["acc"].append(s.acceptance_rate)
        out["meancos"].append(float(s.mean_direction() @ w))
        out["bd_mean"].append(float(s.beta_demo.mean()) if s.beta_demo is not None else np.nan)
        if q in gold_at:
            gold = learner.belief.sample(
                SamplerSettings(n_samples=100, n_chains=100, burn_in=800, thin=1),
                rng=np.random.default_rng([seed, q, 7]),
            )
            out["gold"].append((q, alignment(w, gold), float(gold.mean_direction() @ w)))

    record(0)
    for q in range(1, n_queries + 1):
        selection = learner.select()
        learner.update(selection.index, int(user(query_set.query(selection.index))))
        record(q)
    out.update(wrong=user.n_wrong, w=w.tolist(), demo=np.asarray(demo).tolist())
    return out


def _range(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        low, _, high = part.partition("-")
        out += list(range(int(low), int(high or low) + 1))
    return out


def summarize(paths: list[str], reference: str | None) -> None:
    """Mean ± s.e. of alignment at the checkpoints per (domain, variant), the sampler's
    diagnostics, and the paired difference to ``reference`` with a Wilcoxon p."""
    runs: dict[tuple[str, str], dict[int, dict[str, Any]]] = defaultdict(dict)
    for path in paths:
        with open(path) as handle:
            for line in handle:
                if line.strip():
                    r = json.loads(line)
                    runs[r["domain"], r["variant"]][r["seed"]] = r
    for (domain, name), by_seed in sorted(runs.items()):
        seeds = sorted(by_seed)
        curves = np.array([by_seed[s]["alignment"] for s in seeds])
        shown = [c for c in CHECKPOINTS if c < curves.shape[1]]
        se = curves.std(axis=0, ddof=1) / np.sqrt(len(seeds)) if len(seeds) > 1 else 0 * curves[0]
        line = f"{domain:12s} {name:18s} n={len(seeds):2d} " + " ".join(
            f"{curves[:, c].mean():.3f}±{se[c]:.3f}" for c in shown
        )
        ess = np.mean([np.mean(by_seed[s]["ess"]) for s in seeds])
        acc = np.mean([np.mean(by_seed[s]["acc"]) for s in seeds])
        line += f" | ESS {ess:.0f} acceptance {acc:.2f}"
        learned = np.array([by_seed[s]["bd_mean"] for s in seeds], dtype=float)
        if np.isfinite(learned).any():
            line += " | beta_D " + " ".join(f"{np.nanmean(learned[:, c]):.2f}" for c in shown)
        gold: dict[int, list[float]] = defaultdict(list)
        for s in seeds:
            for q, value, _ in by_seed[s]["gold"]:
                gold[q].append(value)
        if gold:
            line += " | long sampler " + " ".join(
                f"q{q} {np.mean(v):.3f}" for q, v in sorted(gold.items())
            )
        other = runs.get((domain, reference or ""))
        if other and name != reference:
            common = [s for s in seeds if s in other]
            cells = []
            for c in shown:
                d = np.array(
                    [by_seed[s]["alignment"][c] - other[s]["alignment"][c] for s in common]
                )
                p = stats.wilcoxon(d).pvalue if len(d) > 1 and np.any(d != 0) else 1.0
                cells.append(f"{d.mean():+.3f} (p {p:.2g})")
            line += f" | vs {reference} " + " ".join(cells)
        print(line)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domain", default="driver")
    parser.add_argument("--users", default="0-7", help="seeds, e.g. 0-15 or 0,3,5")
    parser.add_argument("--variants", default="paper1,norm5,inc5,lbdinc10")
    parser.add_argument("--queries", type=int, default=25)
    parser.add_argument("--user-beta", type=float, default=1.0)
    parser.add_argument("--demo-source", default="optimize")
    parser.add_argument("--query-set-size", type=int, default=20_000)
    parser.add_argument("--gold", default="", help="queries at which to run a long sampler")
    parser.add_argument("--out", help="append one JSON line per run here")
    parser.add_argument("--summary", nargs="+", metavar="RUNS.jsonl", help="summarize files")
    parser.add_argument("--ref", default=None, help="with --summary: the paired reference")
    args = parser.parse_args()
    if args.summary:
        summarize(args.summary, args.ref)
        return
    gold_at = tuple(int(x) for x in args.gold.split(",") if x)
    start = time.perf_counter()
    for seed in _range(args.users):
        for name in args.variants.split(","):
            r = run_one(
                args.domain,
                seed,
                name,
                args.queries,
                args.user_beta,
                args.demo_source,
                args.query_set_size,
                gold_at,
            )
            if args.out:
                with open(args.out, "a") as handle:
                    handle.write(json.dumps(r) + "\n")
            shown = " ".join(f"{r['alignment'][c]:.3f}" for c in CHECKPOINTS if c <= args.queries)
            print(
                f"{args.domain} user {seed} {name:18s} {shown} ESS {np.mean(r['ess']):.0f} "
                f"acceptance {np.mean(r['acc']):.2f} ({time.perf_counter() - start:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
