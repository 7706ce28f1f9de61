"""The domain interface: a robot whose trajectories have features.

A domain is a deterministic system. A trajectory is fully given by its
*parameters*: optionally some initial-state values, then control values held
constant over ``n_chunks`` equal chunks of the ``horizon``. A teleoperated
demonstration is not chunked: :meth:`Domain.rollout_controls` takes one
control per step.

To bring your own robot, subclass :class:`Domain`, set the class attributes,
implement :meth:`Domain.rollout_controls` and :meth:`Domain.trajectory_features`
(and :meth:`Domain.render` if a person is to see it), and register it with
:func:`register`.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

from dempref.errors import InputError
from dempref.util._checks import as_float_array
from dempref.util.registry import Registry
from dempref.util.seeding import RngLike, as_generator


@dataclass(frozen=True)
class Trajectory:
    """One rollout.

    Attributes:
        states: ``(T + 1, n_state)``, initial state first (fewer rows when an
            episode ends early).
        controls: ``(T, n_control)`` applied controls.
        extra: domain-specific arrays (e.g. the other car's states).
    """

    states: np.ndarray
    controls: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class AuthorsDemo:
    """One demonstration as the authors' code made it (see
    :meth:`Domain.authors_demonstration`).

    Attributes:
        features: ``(d,)`` its features in the domain's feature map.
        trajectory: the rollout, or None when only the features are known.
    """

    features: np.ndarray
    trajectory: Trajectory | None = None


@dataclass(frozen=True)
class Reading:
    """A feature's value read as a quantity a person knows: Driver's ``lane`` as a distance
    from a lane centre in lane widths, Fetch's ``goal`` as a distance in metres.

    Features average over a trajectory, so the quantity is the *equivalent* steady value:
    the one that, held for the whole trajectory, gives that feature (the typical value).

    Attributes:
        quantity: what is measured, a noun phrase ("distance from a lane centre").
        unit: the unit written after a number ("lane widths", "m", "°"); may be empty.
        of: feature values (any shape) -> the quantity, elementwise and monotone.
        digits: significant digits shown.
    """

    quantity: str
    unit: str
    of: Callable[[np.ndarray], np.ndarray]
    digits: int = 2

    def format(self, value: float) -> str:
        """One feature value as its quantity: ``"0.31 lane widths"``, ``"12°"``."""
        number = float(np.asarray(self.of(np.asarray([value], dtype=np.float64)))[0])
        shown = f"{number:.{self.digits}g}"
        return shown + self.unit if self.unit in ("°", "%") else f"{shown} {self.unit}".rstrip()


@dataclass(frozen=True)
class Notable:
    """Something a person watching a trajectory notices (a crash, leaving the road).

    Attributes:
        kind: a short key, e.g. ``"crash"``; the same kind in two options is no difference.
        phrase: what the trajectory does, a verb phrase ("crashes into the other car").
        time: seconds into the trajectory when it first happens.
        feature: the feature that says the same, if one does (an explanation that
            names the event need not name that difference again).
    """

    kind: str
    phrase: str
    time: float
    feature: str | None = None


@dataclass(frozen=True)
class FeatureWords:
    """How one feature reads to a person: its name in words, what more and less of it does,
    and its value as a quantity (:class:`Reading`, or None: then as a rank among the
    robot's random tries)."""

    feature: str
    label: str
    larger: str
    smaller: str
    reading: Reading | None = None


DRAWERS = ("road", "state-plots", "lander")
"""The drawings the web page has (``static/app.js``, ``DRAWERS``): Driver's road with the
other car, LDS's state plots, Lunar Lander's scene and poses."""

LIVE_SIMULATORS = ("lander", "arm")
"""The live teleoperations the app has, each a server-side simulator
(``dempref.app.teleop``) and the page's key bindings and drawing (``static/teleop.js``):
a Box2D lander, a MuJoCo arm's gripper."""


@dataclass(frozen=True)
class Presentation:
    """How the web app shows a domain's trajectories and lets a person demonstrate on it.

    A domain declares it as its class attribute :attr:`Domain.presentation`; the app
    reads it there and keys nothing on a domain's name.

    Attributes:
        drawer: the page's drawing of a trajectory from its states (one of
            :data:`DRAWERS`), or ``None``: the server renders frames
            (:meth:`Domain.render`) and the page plays them as a strip.
        drawn_size: ``(width, height)`` in CSS pixels of a drawn player's canvas.
        render_options: keyword arguments of :meth:`Domain.render` for the web's strips
            (frame size, frame rate, camera, shadows).
        live: the live teleoperation of a domain with ``teleoperation = "server"``
            (one of :data:`LIVE_SIMULATORS`), or ``None``.
        default_cost: epsilon (bits) of a question's constant cost a session starts
            with, by reward model (``"linear"``, ``"gp"``), as tuned by ``dempref
            experiment app-cost`` / ``stopping-constant``; ``None`` (or a reward it
            does not name): not tuned, and the app says so and asks with no cost.
    """

    drawer: str | None = None
    drawn_size: tuple[int, int] | None = None
    render_options: Mapping[str, Any] = field(default_factory=dict)
    live: str | None = None
    default_cost: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        if self.drawer is not None and self.drawer not in DRAWERS:
            raise InputError(
                f"`drawer` must be one of {', '.join(DRAWERS)} or None (frames rendered on "
                f"the server); got {self.drawer!r}."
            )
        if self.drawer is not None and self.drawn_size is None:
            raise InputError(f"a domain drawn by the page ({self.drawer!r}) needs `drawn_size`.")
        if self.live is not None and self.live not in LIVE_SIMULATORS:
            raise InputError(
                f"`live` must be one of {', '.join(LIVE_SIMULATORS)} or None; got {self.live!r}."
            )

    def cost(self, reward: str) -> float | None:
        """The tuned default cost with ``reward``, or ``None`` (not tuned)."""
        return None if self.default_cost is None else self.default_cost.get(reward)


class Domain(ABC):
    """A simulation domain; subclasses set the class attributes below.

    Attributes:
        name: registry name.
        feature_names: one short name per feature, in order (``d`` of them).
        horizon: number of control steps ``T``.
        dt: seconds of simulated time per control step (for real-time display).
        n_chunks: control chunks of a parameter vector.
        control_low, control_high: bounds of one control, shape ``(n_control,)``.
        initial_low, initial_high: bounds of the initial-state parameters that
            precede the controls, shape ``(n_initial,)`` (empty for most domains).
        smooth: whether features change smoothly with the parameters, so that
            gradient-based optimization works (simulated contact physics and
            episodes that end early are not smooth).
        teleoperation: how a person demonstrates live: ``"browser"`` (the page
            replicates the dynamics and steps them itself), ``"server"`` (the page
            sends the keys and the server steps the simulator), or None (no live
            teleoperation: the person picks a demonstration from a gallery).
        speed: ``"fast"`` when the features of many trajectories are computed
            vectorized (a 100,000-query set in seconds), ``"slow"`` when a
            simulator steps every rollout (the app then offers fewer candidates).
        rollout_seconds: wall-clock seconds :meth:`batch_features` takes per
            trajectory of a slow domain on an idle 2-core machine, where that is
            long enough to matter (the app then simulates fewer random tries before
            its first question); None for a fast rollout.
        phrases: per feature name, what a trajectory with a larger and with a
            smaller value of it does, in plain words (``(larger, smaller)``); the
            app explains queries with them. Features without one get a generic
            phrase.
        title: the domain's name for a person ("Driver: a car on a highway");
            default its registry name.
        display_names: per feature name, the feature in words, a noun phrase
            ("closeness to the other car"), where the short name would not do.
        readings: per feature name, its value as a quantity in the domain's units
            (:class:`Reading`); the app says "best at about 0.3 lane widths from a
            lane centre" with it. Features without one are read by their rank
            among the robot's random tries.
        reference_weights: hand-tuned true weights ``(d,)`` of the paper's
            demonstration runs (not normalized), or None when the domain has none.
        feature_map: which of the domain's feature maps this is: ``"default"``
            (ours) or ``"paper"`` (the authors' code's, see :func:`make`).
        authors_demos: how the authors' code gave ``L`` demonstrations of this
            domain: ``"copies"`` (a deterministic procedure, so ``L`` identical
            copies), ``"independent"`` (each from its own random starts),
            ``"single"`` (one demonstration whatever ``L``), or None (none).
        authors_demo_note: one plain sentence saying what the authors'
            demonstrations are here, for reports and the command line.
        authors_queries: how the authors' code made this domain's queries:
            ``"optimized"`` (continuous optimization), ``"random"`` (uniformly
            random trajectories), or None (see :mod:`dempref.queries.authors`).
        presentation: how the web app shows the domain (:class:`Presentation`: the
            page's drawing or server-rendered frames, live teleoperation, the default
            cost of a question); the default: rendered frames, not tuned.
    """

    name: ClassVar[str]
    feature_names: ClassVar[tuple[str, ...]]
    horizon: ClassVar[int]
    dt: ClassVar[float]
    n_chunks: ClassVar[int]
    control_low: ClassVar[np.ndarray]
    control_high: ClassVar[np.ndarray]
    initial_low: ClassVar[np.ndarray] = np.zeros(0)
    initial_high: ClassVar[np.ndarray] = np.zeros(0)
    smooth: ClassVar[bool] = True
    teleoperation: ClassVar[Literal["browser", "server"] | None] = None
    speed: ClassVar[Literal["fast", "slow"]] = "slow"
    rollout_seconds: ClassVar[float | None] = None
    phrases: ClassVar[Mapping[str, tuple[str, str]]] = {}
    title: ClassVar[str] = ""
    display_names: ClassVar[Mapping[str, str]] = {}
    readings: ClassVar[Mapping[str, Reading]] = {}
    reference_weights: ClassVar[tuple[float, ...] | None] = None
    feature_map: ClassVar[str] = "default"
    authors_demos: ClassVar[Literal["copies", "independent", "single"] | None] = None
    authors_demo_note: ClassVar[str] = ""
    authors_queries: ClassVar[Literal["optimized", "random"] | None] = None
    presentation: ClassVar[Presentation] = Presentation()

    @property
    def key(self) -> str:
        """The domain's registry key: its name, or ``name@feature_map`` for a variant
        (what :func:`make` takes back, and what query-set caches are keyed by)."""
        return domain_key(self.name, self.feature_map)

    # ----- words --------------------------------------------------------------------
    @classmethod
    def feature_words(cls, name: str) -> FeatureWords:
        """How feature ``name`` reads to a person (generic words for a feature the class
        does not describe)."""
        label = cls.display_names.get(name, name.replace("_", " "))
        larger, smaller = cls.phrases.get(
            name, (f"scores higher on {label}", f"scores lower on {label}")
        )
        return FeatureWords(name, label, larger, smaller, cls.readings.get(name))

    def notable(self, trajectory: Trajectory) -> list[Notable]:
        """What a person watching ``trajectory`` notices (a crash, leaving the road), in the
        order it happens; none by default."""
        return []

    # ----- sizes -----------------------------------------------------------------
    @property
    def d(self) -> int:
        """Feature dimension."""
        return len(self.feature_names)

    @property
    def n_control(self) -> int:
        """Dimension of one control."""
        return len(self.control_low)

    @property
    def n_initial(self) -> int:
        """Number of initial-state parameters."""
        return len(self.initial_low)

    @property
    def n_params(self) -> int:
        """Length of a parameter vector."""
        return self.n_initial + self.n_chunks * self.n_control

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds ``(low, high)`` of a parameter vector, each ``(n_params,)``."""
        low = np.concatenate([self.initial_low, np.tile(self.control_low, self.n_chunks)])
        high = np.concatenate([self.initial_high, np.tile(self.control_high, self.n_chunks)])
        return low, high

    # ----- parameters -------------------------------------------------------------
    def sample_params(self, n: int, *, rng: RngLike = None) -> np.ndarray:
        """``n`` parameter vectors uniform in the box; ``(n, n_params)``."""
        low, high = self.bounds
        return as_generator(rng).uniform(low, high, size=(n, self.n_params))

    def check_params(self, params: Any) -> np.ndarray:
        """Return ``params`` as ``(n, n_params)`` floats inside the bounds (1-D input allowed)."""
        array = as_float_array("params", params, ndim=(1, 2), shape_hint=f"(n, {self.n_params})")
        array = np.atleast_2d(array)
        if array.shape[1] != self.n_params:
            raise InputError(
                f"`params` of domain {self.name!r} must have {self.n_params} values per trajectory "
                f"({self.n_initial} initial-state values, then {self.n_chunks} chunks of "
                f"{self.n_control} controls); got {array.shape[1]}."
            )
        low, high = self.bounds
        tol = 1e-9 * np.maximum(1.0, high - low)
        if np.any(array < low - tol) or np.any(array > high + tol):
            raise InputError(
                f"`params` of domain {self.name!r} must lie within the bounds "
                f"low={np.round(low, 3).tolist()}, high={np.round(high, 3).tolist()}."
            )
        return np.clip(array, low, high)

    def check_controls(self, controls: Any, *, allow_short: bool = False) -> np.ndarray:
        """Return per-step ``controls`` as ``(n_steps, n_control)`` floats within the bounds.

        ``n_steps`` must equal ``horizon``; with ``allow_short`` any ``1..horizon``
        is accepted (a teleoperated episode that ended early).
        """
        hint = f"({self.horizon}, {self.n_control})"
        array = as_float_array("controls", controls, ndim=2, shape_hint=hint)
        n_steps, n_control = array.shape
        steps_ok = n_steps == self.horizon or (allow_short and n_steps <= self.horizon)
        if n_control != self.n_control or not steps_ok:
            steps = f"1..{self.horizon}" if allow_short else str(self.horizon)
            raise InputError(
                f"`controls` of domain {self.name!r} must have shape {hint} ({steps} steps of "
                f"{self.n_control} controls, one row per step); got shape {array.shape}."
            )
        low, high = self.control_low, self.control_high
        tol = 1e-9 * np.maximum(1.0, high - low)
        outside = np.any((array < low - tol) | (array > high + tol), axis=1)
        if np.any(outside):
            step = int(np.argmax(outside))
            raise InputError(
                f"`controls` of domain {self.name!r} must lie within the control bounds "
                f"low={np.round(low, 3).tolist()}, high={np.round(high, 3).tolist()}; "
                f"step {step} holds {np.round(array[step], 3).tolist()}."
            )
        return np.clip(array, low, high)

    def split_params(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split ``(n, n_params)`` into initial values ``(n, n_initial)`` and
        per-step controls ``(n, horizon, n_control)`` (each chunk held for
        ``horizon / n_chunks`` steps; when that does not divide, step ``t`` takes
        chunk ``floor(t * n_chunks / horizon)``)."""
        initial = params[:, : self.n_initial]
        chunks = params[:, self.n_initial :].reshape(len(params), self.n_chunks, self.n_control)
        step_chunk = np.minimum(
            np.arange(self.horizon) * self.n_chunks // self.horizon, self.n_chunks - 1
        )
        return initial, chunks[:, step_chunk, :]

    # ----- rollouts and features -----------------------------------------------------
    def rollout(self, params: Any) -> Trajectory:
        """Roll out one parameter vector ``(n_params,)``."""
        initial, controls = self.split_params(self.check_params(params))
        return self.rollout_controls(controls[0], initial=initial[0])

    @abstractmethod
    def rollout_controls(
        self, controls: np.ndarray, *, initial: np.ndarray | None = None
    ) -> Trajectory:
        """Roll out one control per step, ``controls`` of shape ``(horizon, n_control)``."""

    @abstractmethod
    def trajectory_features(self, trajectory: Trajectory) -> np.ndarray:
        """Features ``(d,)`` of a trajectory."""

    def features(self, params: Any) -> np.ndarray:
        """Features of one parameter vector, ``(d,)``."""
        return self.trajectory_features(self.rollout(params))

    def batch_features(self, params: Any) -> np.ndarray:
        """Features of many parameter vectors ``(n, n_params)`` -> ``(n, d)``.

        Subclasses override this with a vectorized or batched path; this
        default loops over trajectories.
        """
        array = self.check_params(params)
        return np.stack([self.trajectory_features(self.rollout(row)) for row in array])

    def authors_demonstration(self, weights: Any, *, rng: RngLike = None) -> AuthorsDemo:
        """One demonstration under reward ``weights`` as the authors' code made it (only
        the ``features="paper"`` variants of Driver, Lunar Lander and Fetch have one;
        :func:`dempref.domains.trajopt.authors_demonstrations` gives ``L`` of them)."""
        raise InputError(
            f"domain {self.key!r} has no demonstration procedure of the authors' code; "
            "driver, lunar_lander and fetch have one with features='paper' "
            "(--domain-features paper)."
        )

    def render(self, trajectory: Trajectory, **options: Any) -> list[np.ndarray]:
        """RGB frames ``(H, W, 3)`` uint8 showing the trajectory to a person."""
        raise NotImplementedError(f"domain {self.name!r} has no renderer")

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Release simulators and renderers (no-op by default)."""


def _check_factory(key: str, factory: Any) -> None:
    if not callable(factory):
        raise InputError(
            f"domain {key!r} must be registered with a Domain class or a function that "
            f"returns a Domain; got {factory!r}."
        )
    _, features = split_key(key)
    if features not in FEATURE_MAPS:
        raise InputError(f"`features` must be one of {', '.join(FEATURE_MAPS)}; got {features!r}.")


DOMAINS: Registry[Callable[..., Domain]] = Registry(
    "domain", argument="domain", group="dempref.domains", check=_check_factory
)
"""Domain factories by registry key (a domain's name, or ``"{name}@{features}"`` for a
feature-map variant): a live :class:`~dempref.util.registry.Registry`. A plugin registers a
domain with :func:`register`, or through the entry-point group ``dempref.domains`` (the
entry point's name is the domain's, its object a :class:`Domain` class or factory)."""

FEATURE_MAPS = ("default", "paper")
"""The feature maps a domain may have: ours (``"default"``) and the one of the authors'
published code (``"paper"``; only some domains have it, see :func:`feature_maps`)."""

KEY_SEPARATOR = "@"
"""Joins a domain's name and a feature map other than the default into one key,
e.g. ``"driver@paper"``."""


def domain_key(name: str, features: str = "default") -> str:
    """The registry key of domain ``name`` with feature map ``features``: the name itself
    for the default map, else ``"{name}@{features}"``."""
    return name if features == "default" else f"{name}{KEY_SEPARATOR}{features}"


def split_key(key: str) -> tuple[str, str]:
    """``(name, feature map)`` of a registry key (the inverse of :func:`domain_key`)."""
    name, _, features = str(key).partition(KEY_SEPARATOR)
    return name, features or "default"


def register(name: str, factory: Callable[..., Domain], *, features: str = "default") -> None:
    """Register a domain factory under ``name`` for :func:`make`; ``features`` names the
    feature map it implements when it is a variant of a domain already registered."""
    if features not in FEATURE_MAPS:
        raise InputError(f"`features` must be one of {', '.join(FEATURE_MAPS)}; got {features!r}.")
    if KEY_SEPARATOR in name:
        raise InputError(f"a domain name must not contain {KEY_SEPARATOR!r}; got {name!r}.")
    DOMAINS.register(domain_key(name, features), factory, replace=True)


def names(*, registration_order: bool = False) -> list[str]:
    """Names of the registered domains, sorted (or in the order they were registered).

    Feature-map variants are not listed (see :func:`feature_maps`)."""
    found = [key for key in DOMAINS if KEY_SEPARATOR not in key]
    return found if registration_order else sorted(found)


def feature_maps(name: str) -> list[str]:
    """The feature maps domain ``name`` has, ``"default"`` first."""
    _check_name(name)
    return [f for f in FEATURE_MAPS if domain_key(name, f) in DOMAINS]


def resolve_key(name: str, features: str | None = None) -> str:
    """The registry key of ``name`` (a name or a key) with ``features``, checked: e.g.
    ``resolve_key("driver", "paper") == "driver@paper"``.

    Raises:
        InputError: an unknown domain, or a feature map the domain does not have.
    """
    base, in_key = split_key(name)
    if features is not None and KEY_SEPARATOR in str(name) and features != in_key:
        raise InputError(
            f"domain {name!r} already names the feature map {in_key!r}; got "
            f"features={features!r} as well. Give the plain name with `features`."
        )
    chosen = in_key if features is None else features
    if chosen not in FEATURE_MAPS:
        raise InputError(f"`features` must be one of {', '.join(FEATURE_MAPS)}; got {chosen!r}.")
    _check_name(base)
    key = domain_key(base, chosen)
    if key not in DOMAINS:
        raise InputError(
            f"domain {base!r} has no {chosen!r} feature map; it has "
            f"{', '.join(feature_maps(base))}. See docs/domains.md for which domains have "
            "the authors' feature map."
        )
    return key


def _check_name(name: str) -> None:
    if name not in DOMAINS:
        raise InputError(f"unknown domain {name!r}; expected one of {', '.join(names())}.")


def domain_class(name: str, *, features: str | None = None) -> type[Domain]:
    """The class of domain ``name``, whose attributes are the domain's facts
    (:attr:`Domain.teleoperation`, :attr:`Domain.speed`, ...), without making one.

    ``name`` may be a key such as ``"driver@paper"``, or a name with ``features``.
    A factory registered by :mod:`dempref.domains` imports the class's module; a
    class registered as its own factory is returned as is; any other factory is
    called once to see the class of what it makes.
    """
    factory = DOMAINS[resolve_key(name, features)]
    if isinstance(factory, type) and issubclass(factory, Domain):
        return factory
    load = getattr(factory, "domain_class", None)
    if load is not None:
        return load()
    domain = factory()
    try:
        return type(domain)
    finally:
        domain.close()


def make(name: str, *, features: str | None = None, **kwargs: Any) -> Domain:
    """Return a new domain by name, e.g. ``make("driver")``.

    ``features="paper"`` gives the domain with the feature map of the authors' published
    code where it differs from ours (``make("driver", features="paper")``; the key
    ``make("driver@paper")`` is the same); the default is ours. Which domains have it,
    and what it is, is in ``docs/domains.md``.

    Raises:
        InputError: for an unknown name or feature map, or an argument the domain
            does not take.
    """
    key = resolve_key(name, features)
    if kwargs:
        parameters = inspect.signature(domain_class(key)).parameters.values()
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
            accepted = [
                p.name for p in parameters if p.kind is not inspect.Parameter.VAR_POSITIONAL
            ]
            unknown = sorted(set(kwargs) - set(accepted))
            if unknown:
                raise InputError(
                    f"domain {key!r} takes no argument {', '.join(map(repr, unknown))}; "
                    + (f"it takes {', '.join(accepted)}." if accepted else "it takes none.")
                )
    return DOMAINS[key](**kwargs)
