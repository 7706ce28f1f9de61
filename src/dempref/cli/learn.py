"""``dempref learn``: re-learn a belief offline from a dataset file (JSON lines)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from dempref.cli._common import check_output_file, write_json
from dempref.cli._names import DEMO_LIKELIHOODS, LEARNED
from dempref.cli._spec_flags import add_spec_arguments, as_flags, spec_from_args
from dempref.errors import InputError
from dempref.ranges import ranged, ranged_list

if TYPE_CHECKING:
    from dempref.util.diagnostics import Diagnostic

NAME = "learn"
HELP = "learn a reward offline from recorded demonstrations and answers (a dataset file)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data", required=True, metavar="FILE.jsonl", help="a dempref-dataset file"
    )
    add_spec_arguments(
        parser,
        ("choice", "beta", "delta"),
        groups=("reward", "sampler"),
        defaults={"choice": "the file's", "beta": "the file's", "delta": "the file's"},
    )
    parser.add_argument(
        "--beta-demo",
        type=_beta_demo,
        default=None,
        metavar="BD",
        help=f"rationality of the demonstrations, a number or {LEARNED!r} (jointly with the "
        "weights); default the file's",
    )
    likelihood = parser.add_mutually_exclusive_group()
    likelihood.add_argument(
        "--demo-likelihood",
        choices=DEMO_LIKELIHOODS,
        default=None,
        help="compare demonstrations with the file's trajectory records (inclusive: the "
        "demonstration among them; normalized: the records alone) or use the paper's "
        "unnormalized term (default: the file's; inclusive when it has trajectory records)",
    )
    likelihood.add_argument(
        "--normalized",
        action="store_const",
        const="normalized",
        dest="demo_likelihood",
        help="the same as --demo-likelihood normalized",
    )
    parser.add_argument("--seed", type=ranged("seed"), default=0, metavar="S")
    parser.add_argument(
        "--true-weights",
        type=ranged_list("weight"),
        default=None,
        metavar="w1,w2,...",
        help="for the alignment (default: the file's true_weights, if any)",
    )
    parser.add_argument("--json", metavar="OUT.json", help="write the result as JSON")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from dempref.core.metrics import alignment
    from dempref.datasets import read_dataset
    from dempref.learned import summarize

    check_output_file("--json", args.json)
    spec = spec_from_args(args)
    dataset = read_dataset(args.data)
    choice = dataset.choice_model(args.choice, beta=args.beta, delta=args.delta)
    reward_model = spec.reward_model()
    # A reward linear in the features needs only the file's dimension; another is
    # standardized on the file's trajectories.
    linear = reward_model.linear_in_features
    reference = None if linear else dataset.reference_set()
    reward = reward_model.bind(dataset if linear else reference)
    try:
        belief = dataset.belief(
            choice,
            beta_demo=args.beta_demo,
            demo_likelihood=args.demo_likelihood,
            reward=reward,
        )
    except InputError as exc:
        if choice.name == dataset.choice["name"]:
            raise InputError(_as_flags(str(exc))) from None
        raise InputError(
            f"{exc} The file's answers were given to {dataset.choice['name']!r} queries; "
            f"--choice {choice.name} cannot read them all."
        ) from None
    samples = belief.sample(spec.sampler(), rng=args.seed)
    true_weights = args.true_weights
    if true_weights is None and dataset.true_weights is not None:
        true_weights = dataset.true_weights
    if true_weights is not None and len(true_weights) != dataset.d:
        raise InputError(
            f"--true-weights has {len(true_weights)} values but the data have d = {dataset.d}."
        )
    names = dataset.feature_names or tuple(f"f{i}" for i in range(dataset.d))
    weights, summary = np.asarray(samples.weights), None
    if not linear:  # no weight per feature: each sample's linear fit, and the shapes
        trajectories = reference.trajectory_features

        def rewards(features: np.ndarray) -> np.ndarray:
            return reward.rewards(samples, features)

        weights = np.asarray(reward.linear_weights(samples, trajectories))
        summary = summarize(rewards, trajectories, names, beta=float(getattr(choice, "beta", 1.0)))
    mean = weights.mean(axis=0)
    estimate = mean / (np.linalg.norm(mean) or 1.0)
    value = None if true_weights is None else alignment(true_weights, weights)
    lines = [
        f"learned from {len(dataset.demonstrations)} demonstrations and "
        f"{belief.n_answers} {choice.name} answers ({dataset.n_queries - belief.n_answers} unused)"
        + ("" if linear else f", {reward_model.title} (D = {reward.d})"),
        ("estimate: " if linear else "estimate (of the linear fits): ")
        + ", ".join(f"{n} {w:+.3f}" for n, w in zip(names, estimate, strict=True)),
        f"acceptance rate {samples.acceptance_rate:.2f}, ESS {samples.ess:.0f}",
    ]
    for feature in summary or ():
        lines.append(
            f"  {feature['feature']}: {feature['phrase']} (matters {feature['matters_text']}; "
            f"{feature['certainty']:.0%} of the samples agree)"
        )
    if value is not None:
        lines.append(f"alignment: {value:.3f}")
    lines += [diagnostic_line(d) for d in samples.diagnostics]
    print("\n".join(lines))
    if args.json:
        write_json(
            args.json,
            {
                "estimate": estimate.tolist(),
                "alignment": value,
                "feature_names": list(names),
                "choice": {"name": choice.name, **_params(choice)},
                "n_demonstrations": len(dataset.demonstrations),
                "n_answers": belief.n_answers,
                "samples": np.asarray(samples.weights).tolist(),
                "acceptance_rate": samples.acceptance_rate,
                "ess": samples.ess,
            }
            | (
                {}
                if linear
                else {
                    "reward": reward_model.to_dict(),
                    "linear_fits": weights.tolist(),
                    "features": summary,
                }
            ),
        )
    return 0


def _beta_demo(text: str) -> float | str:
    """``--beta-demo``: a number in its declared range, or ``learned``."""
    if text == LEARNED:
        return text
    try:
        return ranged("beta_demo")(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (or {LEARNED!r})") from None


_beta_demo.range_name = "beta_demo"  # type: ignore[attr-defined] - read by the tests


def _params(choice: object) -> dict[str, float]:
    return {k: float(getattr(choice, k)) for k in ("beta", "delta") if hasattr(choice, k)}


def diagnostic_line(diagnostic: Diagnostic) -> str:
    """One of the sampler's diagnostics as a line for a person: a warning names the
    options that fix it, a note says what its number means."""
    if diagnostic.level != "warning":
        if diagnostic.kind == "evaluations":
            return (
                f"note: {diagnostic.message} (each step of the GP's elliptical slice sampler "
                "tries points on an ellipse through the current sample, shrinking the range "
                "after each miss, until one lies in the slice: 1 means the first point was "
                "always taken, more means the answers constrain the reward more sharply "
                "than the sampler's Gaussian reference; it is what a step costs, not an error)"
            )
        return f"note: {diagnostic.message}"
    return f"warning: {_as_flags(diagnostic.message)}"


_FLAGS = {
    "demo_likelihood 'paper'": "--demo-likelihood paper",
    "demo_likelihood 'normalized'": "--demo-likelihood normalized",
    "demo_likelihood 'inclusive'": "--demo-likelihood inclusive",
}


def _as_flags(message: str) -> str:
    """The library's message with its parameters named as this command's options."""
    for name, flag in _FLAGS.items():
        message = message.replace(name, flag)
    return as_flags(message)
