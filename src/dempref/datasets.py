"""Datasets in and out: demonstrations, queries and answers as versioned JSON lines.

The format (``dempref-dataset``, version 1) is UTF-8 text, one JSON object
per line; ``docs/peer-parity.md`` describes it with an example.

* Line 1, the **header**::

    {"format": "dempref-dataset", "version": 1, "d": 4,
     "feature_names": ["lane", "speed", "heading", "distance"],
     "choice": {"name": "weak", "beta": 1.0, "delta": 1.0},
     "demo_likelihood": "inclusive", "beta_demo": "learned", "true_weights": null,
     "metadata": {"source": "app"}}

  ``d`` and ``choice.name`` (``strict``, ``weak``, ``rank``, ``graded``, ...) are required;
  the rest is optional (``feature_names`` ``null`` or ``d`` strings, the
  choice model's parameters, ``demo_likelihood`` ``"inclusive"`` (default when
  the file has trajectory records), ``"normalized"`` or ``"paper"`` (default
  otherwise), ``beta_demo`` a number, ``"learned"`` (learned jointly with the
  weights) or ``null`` (the likelihood's default: learned for ``"inclusive"``),
  ``true_weights`` ``null`` or ``d`` numbers, ``metadata`` free-form strings).
* Then one **record** per line, in the order the feedback came:

  - ``{"kind": "demonstration", "features": [d numbers]}``
  - ``{"kind": "query", "options": [[d numbers], ...K lists], "answer": 1}`` —
    ``answer`` is the integer answer of the choice model (option index;
    2 = About Equal for weak queries, also written ``"about_equal"``; for
    ``rank`` the ranking's index in ``itertools.permutations`` order, or give
    ``"ranking": [best, ..., worst]`` instead; for ``graded`` 0 .. 4 from "A
    much better" to "B much better", also written as the model's grades,
    ``"a_much_better"`` .. ``"b_much_better"``). Optional: ``"used": false``
    for an answer that must not enter the belief (a dropped About Equal),
    ``"trajectories": [ids]`` (which trajectories of a set were shown) and
    ``"time"`` (ISO 8601).
  - ``{"kind": "trajectory", "features": [d numbers]}`` — optional: a sample
    of the domain's trajectories, the normalizer of the demonstration
    likelihoods over a set (``"inclusive"``, ``"normalized"``; Bayesian IRL, or
    ``Belief(demo_normalizer=...)``).

Blank lines are ignored. Every query of a file has the same number of
options ``K``. Readers reject a higher ``version`` than they know.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dempref.core.belief import DEMO_LIKELIHOODS, LEARNED, NORMALIZED_LIKELIHOODS, Belief
from dempref.core.choice import (
    CHOICE_MODELS,
    ChoiceModel,
    answer_to_ranking,
    check_answers,
    make_choice_model,
    model_parameters,
    ranking_to_answer,
)
from dempref.errors import InputError
from dempref.queries.sets import QuerySet
from dempref.util._checks import MAX_FEATURE, check_rationality, is_real
from dempref.util.files import atomic_write_text

if TYPE_CHECKING:
    from dempref.rewards.base import BoundReward, Reward

FORMAT = "dempref-dataset"
"""The ``format`` field of the header line."""

VERSION = 1
"""The format version this module writes (and the highest it reads)."""


@dataclass(frozen=True, eq=False)
class Dataset:
    """Demonstrations, queries and answers, with what is needed to learn from them again.

    Attributes:
        d: feature dimension.
        choice: the choice model's name and parameters, e.g.
            ``{"name": "weak", "beta": 1.0, "delta": 1.0}``.
        demonstrations: ``(L, d)``.
        queries: ``(n, K, d)`` features of the answered queries.
        answers: ``(n,)`` integer answers.
        used: ``(n,)`` whether each answer enters the belief.
        trajectories: ``(N, d)`` normalizer sample, or ``None``.
        feature_names: ``d`` names, or ``None``.
        beta_demo: rationality of the demonstrations: a number, ``"learned"`` (jointly with
            the weights) or ``None`` (the likelihood's default).
        demo_likelihood: ``"inclusive"``, ``"normalized"`` or ``"paper"``; ``None``: inclusive when
            ``trajectories`` are given.
        true_weights: ``(d,)`` when known (simulations), else ``None``.
        metadata: free-form strings.
        shown: per query the trajectory ids shown, or ``None``.
    """

    d: int
    choice: dict[str, Any]
    demonstrations: np.ndarray
    queries: np.ndarray
    answers: np.ndarray
    used: np.ndarray
    trajectories: np.ndarray | None = None
    feature_names: tuple[str, ...] | None = None
    beta_demo: float | str | None = None
    demo_likelihood: str | None = None
    true_weights: np.ndarray | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    shown: tuple[tuple[int, ...] | None, ...] | None = None

    @property
    def likelihood(self) -> str:
        """The file's demonstration likelihood (its own, or the default for its contents)."""
        if self.demo_likelihood is not None:
            return self.demo_likelihood
        return DEMO_LIKELIHOODS[0] if self.trajectories is not None else "paper"

    @property
    def n_queries(self) -> int:
        """Answered queries in the file."""
        return len(self.answers)

    def choice_model(self, name: str | None = None, **overrides: float) -> ChoiceModel:
        """The file's choice model, or another one (``name``) with the file's parameters."""
        name = name or self.choice["name"]
        params = {k: v for k, v in self.choice.items() if k != "name"}
        params.update({k: v for k, v in overrides.items() if v is not None})
        # Another model keeps the file's parameters it shares (e.g. beta, not delta).
        shared = model_parameters(name)
        return make_choice_model(name, **{k: v for k, v in params.items() if k in shared})

    def belief(
        self,
        choice: ChoiceModel | None = None,
        *,
        beta_demo: float | str | None = None,
        demo_likelihood: str | None = None,
        reward: BoundReward | Reward | str | None = "linear",
    ) -> Belief:
        """The belief conditioned on everything in the file (answers with ``used``).

        Args:
            choice: the model of the answers; default the file's.
            beta_demo: a number or ``"learned"``; default the file's.
            demo_likelihood: ``"inclusive"`` or ``"normalized"`` (over ``trajectories``)
                or ``"paper"``; default the file's (when the reward cannot take the
                file's, e.g. a GP reward the paper's: the reward's first, inclusive).
            reward: the reward model (:mod:`dempref.rewards`), its name, or a reward
                already bound (for a GP reward, to the file's trajectories,
                :meth:`reference_set`); the belief is over its weights, and every
                feature vector is seen through its map. An unbound reward linear in the
                features reads only the file's dimension; another is bound to
                :meth:`reference_set`. ``None``: deprecated spelling of ``"linear"``.

        Raises:
            InputError: if an answer is not valid for ``choice`` (e.g. About
                Equal for a strict model), or a likelihood over a set without trajectories.
        """
        from dempref.rewards import as_reward
        from dempref.rewards.base import make_belief

        if not hasattr(reward, "map"):
            unbound = as_reward(reward)
            reward = unbound.bind(self if unbound.linear_in_features else self.reference_set())
        bound: BoundReward = reward  # type: ignore[assignment]
        takes = bound.spec.demo_likelihoods
        model = choice or self.choice_model()
        likelihood = demo_likelihood
        if likelihood is None:
            likelihood = self.likelihood if self.likelihood in takes else takes[0]
        if likelihood not in takes:
            raise InputError(
                f"{bound.spec.title} does not take demo_likelihood {likelihood!r}; use "
                f"demo_likelihood {takes[0]!r}" + "".join(f" (or {n!r})" for n in takes[1:]) + "."
            )
        # Without demonstrations the demonstration term is empty: nothing to normalize.
        needs_normalizer = len(self.demonstrations) > 0
        if likelihood in NORMALIZED_LIKELIHOODS and self.trajectories is None and needs_normalizer:
            raise InputError(
                f"the {likelihood} demonstration likelihood needs a trajectory sample, and "
                "the file has no 'trajectory' records; use demo_likelihood 'paper'"
                + (" and the linear reward." if "paper" not in takes else ".")
            )
        beta = self.beta_demo if beta_demo is None else beta_demo
        if beta_demo is None and beta == LEARNED and likelihood == "paper":
            # The file's beta_D was learned under its own likelihood; the paper's term
            # cannot learn one (it grows without bound), so it takes its own default.
            beta = None
        normalized = likelihood in NORMALIZED_LIKELIHOODS and self.trajectories is not None
        return make_belief(
            bound,
            model,
            demonstrations=self.demonstrations,
            demo_normalizer=self.trajectories if normalized else None,
            answers=[
                (query, answer)
                for query, answer, use in zip(self.queries, self.answers, self.used, strict=True)
                if use
            ],
            beta_demo=None if beta == LEARNED else beta,
            learn=("beta_demo",) if beta == LEARNED else (),
            demo_likelihood=likelihood,
        )

    def reference_set(self) -> QuerySet:
        """The file's trajectories as a set: its trajectory records, or else every option
        it shows and every demonstration (what a GP reward is standardized on)."""
        if self.trajectories is not None:
            trajectories = self.trajectories
        else:
            shown = self.queries.reshape(-1, self.d) if len(self.queries) else np.zeros((0, self.d))
            trajectories = np.unique(np.vstack([shown, self.demonstrations]), axis=0)
        if len(trajectories) < 2:
            raise InputError(
                f"the file has {len(trajectories)} distinct trajectories; a GP reward is "
                "standardized on at least 2."
            )
        return QuerySet.from_features(trajectories, max_pairs=1)

    @classmethod
    def from_belief(
        cls,
        belief: Belief,
        *,
        feature_names: Any = None,
        true_weights: Any = None,
        metadata: dict[str, str] | None = None,
    ) -> Dataset:
        """The data a belief was conditioned on (e.g. a learner's, to export a session)."""
        choice = {"name": belief.choice.name}
        for key in (f.name for f in dataclasses.fields(belief.choice)):
            value = getattr(belief.choice, key)
            if is_real(value):  # every numeric parameter of the model (a header holds numbers)
                choice[key] = float(value)
        n = belief.n_answers
        return cls(
            d=belief.d,
            choice=choice,
            demonstrations=np.asarray(belief.demonstrations, dtype=float).reshape(-1, belief.d),
            queries=np.asarray(belief.queries, dtype=float),
            answers=np.asarray(belief.answers, dtype=np.int64),
            used=np.ones(n, dtype=bool),
            trajectories=belief.demo_normalizer,
            feature_names=None if feature_names is None else tuple(map(str, feature_names)),
            beta_demo=LEARNED if "beta_demo" in belief.learn else float(belief.beta_demo),
            demo_likelihood=belief.demo_likelihood,
            true_weights=None if true_weights is None else np.asarray(true_weights, float),
            metadata=dict(metadata or {}),
        )


# ----- writing -------------------------------------------------------------------------------
def dataset_lines(dataset: Dataset) -> list[str]:
    """The lines of the file (without newlines), header first."""
    header = {
        "format": FORMAT,
        "version": VERSION,
        "d": dataset.d,
        "feature_names": list(dataset.feature_names) if dataset.feature_names else None,
        "choice": dataset.choice,
        "demo_likelihood": dataset.likelihood,
        "beta_demo": dataset.beta_demo,
        "true_weights": None if dataset.true_weights is None else dataset.true_weights.tolist(),
        "metadata": dataset.metadata,
    }
    lines = [json.dumps(header)]
    lines += [
        json.dumps({"kind": "demonstration", "features": row.tolist()})
        for row in dataset.demonstrations
    ]
    name = dataset.choice["name"]
    for i, (query, answer, use) in enumerate(
        zip(dataset.queries, dataset.answers, dataset.used, strict=True)
    ):
        record: dict[str, Any] = {"kind": "query", "options": query.tolist(), "answer": int(answer)}
        if name == "rank":
            record["ranking"] = list(answer_to_ranking(int(answer), len(query)))
        if not use:
            record["used"] = False
        if dataset.shown is not None and dataset.shown[i] is not None:
            record["trajectories"] = list(dataset.shown[i])
        lines.append(json.dumps(record))
    if dataset.trajectories is not None:
        lines += [
            json.dumps({"kind": "trajectory", "features": row.tolist()})
            for row in dataset.trajectories
        ]
    return lines


def write_dataset(path: str | os.PathLike, dataset: Dataset) -> Path:
    """Write ``dataset`` as a ``dempref-dataset`` JSON-lines file (atomically)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(out, "\n".join(dataset_lines(dataset)) + "\n")


# ----- reading -------------------------------------------------------------------------------
def read_dataset(path: str | os.PathLike) -> Dataset:
    """Read and validate a ``dempref-dataset`` file.

    Raises:
        InputError: naming the file, the line and the field, for a missing
            file, invalid JSON, an unknown format or newer version, or a
            record with the wrong fields, shapes or answers.
    """
    file = Path(path)
    if not file.is_file():
        raise InputError(f"dataset file {str(file)!r} does not exist.")
    data = file.read_bytes()
    if b"\0" in data:
        raise InputError(f"{str(file)!r} is a binary file; expected a JSON-lines dataset (text).")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise InputError(
            f"{str(file)!r}, line {line}: not UTF-8 text; a dataset file is UTF-8 JSON lines."
        ) from None
    return parse_dataset(text.splitlines(), source=str(file))


def parse_dataset(lines: list[str], *, source: str = "<dataset>") -> Dataset:
    """Parse the lines of a dataset file; see :func:`read_dataset`."""
    entries = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            entries.append((number, json.loads(line)))
        except json.JSONDecodeError as exc:
            raise InputError(f"{source}, line {number}: not valid JSON ({exc.msg}).") from None
        except RecursionError:
            raise InputError(
                f"{source}, line {number}: JSON nested too deeply; records are flat objects."
            ) from None
    if not entries:
        raise InputError(f"{source} is empty; expected a header line {{'format': '{FORMAT}'}}.")
    header_line, header = entries[0]
    where = f"{source}, line {header_line}"
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise InputError(
            f'{where}: the first line must be the header with "format": "{FORMAT}"; '
            f"got {str(header)[:80]}."
        )
    version = header.get("version")
    if not isinstance(version, int) or version < 1:
        raise InputError(f"{where}: `version` must be an integer >= 1; got {version!r}.")
    if version > VERSION:
        raise InputError(
            f"{where}: format version {version} is newer than this dempref reads "
            f"(<= {VERSION}); upgrade dempref."
        )
    d = header.get("d")
    if isinstance(d, bool) or not isinstance(d, int) or d < 1:
        raise InputError(f"{where}: `d` must be an integer >= 1; got {d!r}.")
    choice = header.get("choice")
    if not isinstance(choice, dict) or choice.get("name") not in CHOICE_MODELS:
        raise InputError(
            f'{where}: `choice` must be an object with "name" one of '
            f"{', '.join(CHOICE_MODELS)}; got {choice!r}."
        )
    for key, value in choice.items():
        if key != "name" and (not isinstance(value, int | float) or value < 0):
            raise InputError(f"{where}: `choice.{key}` must be a number >= 0; got {value!r}.")
    model = make_choice_model(choice["name"], **{k: v for k, v in choice.items() if k != "name"})
    names = header.get("feature_names")
    if names is not None and (
        not isinstance(names, list) or len(names) != d or not all(isinstance(n, str) for n in names)
    ):
        raise InputError(f"{where}: `feature_names` must be null or {d} strings; got {names!r}.")
    beta_demo = header.get("beta_demo")
    if beta_demo is not None and beta_demo != LEARNED:
        try:
            check_rationality("beta_demo", beta_demo)
        except InputError as exc:
            raise InputError(f"{where}: {exc} It may also be null or {LEARNED!r}.") from None
    likelihood = header.get("demo_likelihood")
    if likelihood is not None and likelihood not in DEMO_LIKELIHOODS:
        raise InputError(
            f"{where}: `demo_likelihood` must be null or one of {', '.join(DEMO_LIKELIHOODS)}; "
            f"got {likelihood!r}."
        )
    true_weights = header.get("true_weights")
    if true_weights is not None:
        true_weights = _vector(true_weights, d, f"{where}: `true_weights`")
    metadata = header.get("metadata") or {}
    if not isinstance(metadata, dict):
        raise InputError(f"{where}: `metadata` must be an object; got {metadata!r}.")

    demos, trajectories, queries, answers, used, shown = [], [], [], [], [], []
    for number, record in entries[1:]:
        where = f"{source}, line {number}"
        if not isinstance(record, dict):
            raise InputError(f"{where}: a record must be a JSON object; got {str(record)[:60]}.")
        kind = record.get("kind")
        if kind == "demonstration":
            demos.append(_vector(record.get("features"), d, f"{where}: `features`"))
        elif kind == "trajectory":
            trajectories.append(_vector(record.get("features"), d, f"{where}: `features`"))
        elif kind == "query":
            options = _options(record.get("options"), d, where)
            if queries and len(options) != len(queries[0]):
                raise InputError(
                    f"{where}: every query of a file has the same number of options; this one "
                    f"has {len(options)}, the first {len(queries[0])}."
                )
            try:
                model.check_options(len(options))
                answer = _answer(record, model, len(options))
                check_answers(model, [answer], len(options))
            except InputError as exc:
                raise InputError(f"{where}: {exc}") from None
            use = record.get("used", True)
            if not isinstance(use, bool):
                raise InputError(f"{where}: `used` must be true or false; got {use!r}.")
            ids = record.get("trajectories")
            if ids is not None and (
                not isinstance(ids, list) or not all(isinstance(i, int) for i in ids)
            ):
                raise InputError(f"{where}: `trajectories` must be a list of integer ids.")
            queries.append(options)
            answers.append(answer)
            used.append(use)
            shown.append(None if ids is None else tuple(ids))
        else:
            raise InputError(
                f"{where}: `kind` must be 'demonstration', 'query' or 'trajectory'; got {kind!r}."
            )
    k = len(queries[0]) if queries else 2
    return Dataset(
        d=d,
        choice=dict(choice),
        demonstrations=np.array(demos, dtype=float).reshape(-1, d),
        queries=np.array(queries, dtype=float).reshape(-1, k, d),
        answers=np.array(answers, dtype=np.int64),
        used=np.array(used, dtype=bool),
        trajectories=np.array(trajectories, dtype=float) if trajectories else None,
        feature_names=tuple(names) if names else None,
        beta_demo=beta_demo if beta_demo in (None, LEARNED) else float(beta_demo),
        demo_likelihood=likelihood,
        true_weights=true_weights,
        metadata={str(k_): str(v) for k_, v in metadata.items()},
        shown=tuple(shown) if any(s is not None for s in shown) else None,
    )


def _vector(value: Any, d: int, where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an integer like 10**400
        array = None
    if array is None or array.shape != (d,) or not np.all(np.isfinite(array)):
        raise InputError(f"{where} must be a list of d = {d} finite numbers; got {value!r}.")
    if np.max(np.abs(array)) > MAX_FEATURE:
        raise InputError(
            f"{where} holds a value as large as {np.max(np.abs(array)):.3g}; at most "
            f"{MAX_FEATURE:.0e} in magnitude (rescale the features)."
        )
    return array


def _options(value: Any, d: int, where: str) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):  # OverflowError: an integer like 10**400
        array = None
    if array is None or array.ndim != 2 or array.shape[1] != d or len(array) < 2:
        raise InputError(
            f"{where}: `options` must be K >= 2 lists of d = {d} numbers; got {str(value)[:80]}."
        )
    if not np.all(np.isfinite(array)):
        raise InputError(f"{where}: `options` holds NaN or infinite values.")
    if np.max(np.abs(array)) > MAX_FEATURE:
        raise InputError(
            f"{where}: `options` holds a value as large as {np.max(np.abs(array)):.3g}; at most "
            f"{MAX_FEATURE:.0e} in magnitude (rescale the features)."
        )
    return array


def _answer(record: dict[str, Any], model: ChoiceModel, n_options: int) -> int:
    if "ranking" in record and model.name == "rank":
        answer = ranking_to_answer(record["ranking"])
        if "answer" in record and record["answer"] != answer:
            raise InputError(
                f"`answer` {record['answer']!r} and `ranking` {record['ranking']!r} disagree."
            )
        return answer
    answer = record.get("answer")
    if isinstance(answer, str) and answer in model.answer_values(n_options):
        return model.encode_answer(answer, n_options)  # as a person gives it ("about_equal")
    if isinstance(answer, bool) or not isinstance(answer, int):
        raise InputError(f"`answer` must be an integer; got {answer!r}.")
    return answer
