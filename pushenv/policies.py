"""Policies by id: a registry modelled on Gymnasium's env registry, and the policy base class.

A *policy* is anything with stable-baselines3's ``predict(observation, state, episode_start,
deterministic) -> (actions, state)``: a planner, an SB3 model, a user's torch module behind a
factory. Every policy of the project is registered here under an id, as Gymnasium registers envs::

    import pushenv.policies as policies

    policy = policies.make("repush-best", "paper")          # a planner
    policy = policies.make("ppo@3", "random")               # an agent's training seed 3
    policy = policies.make("runs/my_ppo.zip", "random")     # any SB3 model file on the env's observation
    policy = policies.make("mypkg.agents:make", "random")   # a factory of one's own: make(scenario, **kwargs)
    policies.register("mine", entry_point="mypkg.agents:make", hidden=64)
    policies.pprint_registry()

``register(id, entry_point="module:factory", **kwargs)`` adds a ``PolicySpec``: the factory is
called as ``factory(scenario, **kwargs)`` with the spec's keyword arguments, overridden by those
given to ``make``. An id with ``<placeholders>`` is a *family* (``fixed-<deg>``, ``<agent>@<seed>``):
``params`` parses each placeholder's text into a keyword argument (ValueError for a bad one), so
one registration covers every name of that form, and one lookup (``spec``) both checks a name and
gives what builds it. ``make`` also takes ``module:attr`` (a factory, imported then) for an id that
is not registered.

The planners and the agents register their own ids where they live; this module learns of them
through the entry-point group ``pushenv.policies`` (``[project.entry-points."pushenv.policies"]``
in their package's metadata), loaded on the first lookup, as Gymnasium loads its env plugins.
Another installed package's policies join the same way. ``straight`` (the baseline) is registered
here.

``BasePolicy`` is the base class of every policy of the project: one public ``predict`` (single
observation (10,) or batch (N, 10), decoded once by ``pushenv.observation.decode``) and one hook,
``_predict``, which receives the decoded states.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.metadata
import inspect
import re
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pushenv.motions import STRAIGHT
from pushenv.observation import OBS_SIZE, DecodedState, decode
from pushenv.scenarios import SCENARIOS

__all__ = [
    "CONTEXT",
    "ENTRY_POINT_GROUP",
    "BasePolicy",
    "PolicySpec",
    "StraightPolicy",
    "check",
    "ids",
    "load_entry_point",
    "make",
    "pprint_registry",
    "register",
    "registry",
    "spec",
    "variants",
]

ENTRY_POINT_GROUP = "pushenv.policies"
CONTEXT = ("noise", "progress", "models_dir")  # what an evaluator may hand a factory that declares it
_PLACEHOLDER = re.compile(r"<([a-z_][a-z0-9_]*)>")

Factory = Callable[..., Any]
EntryPoint = str | Factory


class BasePolicy:
    """SB3's ``predict`` contract, once: subclasses implement ``_predict`` on decoded states.

    ``predict(observation (N, 10) or (10,), state, episode_start, deterministic)`` ->
    ``(actions, state)``: actions (N,) int64 for a batch (N >= 0), a 0-d int64 array for one
    observation, as SB3's ``BasePolicy.predict`` returns them. The observation is decoded first
    (``pushenv.observation.decode``: the same ValueError for every policy on a wrong shape,
    non-finite values or mode columns that are not one-hot). ``batched = True``: the evaluator
    calls the policy once per step with every running episode's row.
    """

    batched: ClassVar[bool] = True

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        decoded = decode(observation)
        n = decoded.robot_x.shape[0]
        batch = np.asarray(observation).reshape(n, OBS_SIZE)
        actions, state = self._predict(decoded, batch, state, episode_start, deterministic)
        actions = np.asarray(actions, dtype=np.int64).reshape(n)
        return (actions.reshape(()) if np.ndim(observation) == 1 else actions), state

    def _predict(
        self, decoded: DecodedState, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        """Actions (N,) for the decoded batch (``observation``: the same rows, (N, 10), as given), and the new state."""
        raise NotImplementedError


class StraightPolicy(BasePolicy):
    """Baseline: always motion 6 (straight ahead, 10 mm per step), whatever it observes.

    A sanity floor: on ``paper`` it succeeds only where the object sits dead ahead (phi_0 = 0,
    the goal lies on the robot's heading), since pushing is unstable; elsewhere it fails.
    """

    def _predict(
        self, decoded: DecodedState, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        return np.full(decoded.robot_x.shape[0], STRAIGHT, dtype=np.int64), state


@dataclass(frozen=True)
class PolicySpec:
    """One registered policy (or family of policies): what builds it and with which arguments.

    - ``id``: the name (``"repush-best"``), or a family's pattern with ``<placeholders>``
      (``"fixed-<deg>"``); a resolved family member has its own id and ``family`` set.
    - ``entry_point``: ``"module:factory"`` or the factory itself, called as
      ``factory(scenario, **kwargs)``.
    - ``kwargs``: the factory's keyword arguments (``make``'s override them).
    - ``params``: for a family, each placeholder's parser (text -> value; ValueError if invalid).
    - ``context``: which of ``CONTEXT`` the factory takes from an evaluator (``noise``: the
      world's noise where a protocol changes it; ``progress``: build bars; ``models_dir``: where
      an agent's models are taken from).
    - ``variants``: ``"module:fn"``, ``fn(scenario, models_dir, **kwargs) -> ids`` that a comparison
      runs and reports across in this id's place (an agent: one id per training seed).
    - ``missing``: ``"module:fn"``, ``fn(scenario, models_dir, **kwargs) -> str | None``: why the
      policy cannot run on ``scenario`` (no model file, no learning library), checked before any work.
    - ``listed``: shown by ``ids()`` (and so in the default comparison).
    """

    id: str
    entry_point: EntryPoint
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    params: Mapping[str, EntryPoint] = field(default_factory=dict)
    context: tuple[str, ...] = ()
    variants: EntryPoint | None = None
    missing: EntryPoint | None = None
    description: str = ""
    listed: bool = True
    family: str | None = None
    own: bool = False  # module:attr, a factory of one's own: any error it raises is bad input, said in one line

    def __hash__(self) -> int:  # kwargs is a dict: hashed by what identifies the spec
        return hash((self.id, self.entry_point if isinstance(self.entry_point, str) else id(self.entry_point)))

    @property
    def is_family(self) -> bool:
        return bool(self.params) and self.family is None

    def why_not(self, scenario: str, models_dir: Any = None) -> str | None:
        """Why this policy cannot run on ``scenario`` (``missing`` says so: no model file, no
        learning library), else None; nothing is built."""
        if self.missing is None:
            return None
        why: str | None = load_entry_point(self.missing)(scenario, models_dir, **self.kwargs)
        return why

    def make(self, scenario: str = "paper", **kwargs: Any) -> Any:
        """The policy on ``scenario``: ``factory(scenario, **{**self.kwargs, **kwargs})``; ValueError
        first if ``missing`` says it cannot run there."""
        if self.is_family:
            raise ValueError(f"{self.id!r} is a family of policies; give one of its names ({self.description})")
        if scenario not in SCENARIOS:
            raise ValueError(f"policy {self.id!r}: unknown scenario {scenario!r}; known: {sorted(SCENARIOS)}")
        why = self.why_not(scenario, kwargs.get("models_dir"))  # a clear refusal before any work
        if why is not None:
            raise ValueError(f"policy {self.id!r}: {why}")
        factory = load_entry_point(self.entry_point)
        merged = {**self.kwargs, **kwargs}
        given = sorted(set(kwargs) - set(self.context)) or sorted(kwargs)  # not those the registry offers
        self._check_call(factory, scenario, merged, given)
        try:
            policy = factory(scenario, **merged)
        except Exception as exc:
            if isinstance(exc, TypeError) and kwargs and ("keyword" in str(exc) or "argument" in str(exc)):
                raise ValueError(f"policy {self.id!r}: bad keyword arguments {given} ({exc})") from exc
            if not (self.own or isinstance(exc, OSError)):  # a missing or unreadable file; any error of one's own
                raise
            raise self._factory_failed(exc) from exc
        if not callable(getattr(policy, "predict", None)):
            raise ValueError(
                f"policy {self.id!r}: its factory returned a {type(policy).__name__}, which has no "
                "predict(observation, state, episode_start, deterministic)"
            )
        return policy

    def _factory_failed(self, exc: Exception) -> ValueError:
        """The one line that a factory's own error becomes (its traceback: call the factory itself)."""
        text = " ".join(str(exc).split()) or "no message"
        return ValueError(f"policy {self.id!r}: its factory raised {type(exc).__name__}: {text}")

    def _check_call(self, factory: Factory, scenario: str, merged: dict[str, Any], given: list[str]) -> None:
        """ValueError if ``factory(scenario, **merged)`` does not fit the signature the factory is
        called with (a wrapper's own, not what it wraps): one that takes no scenario names the
        factory, one that lacks or refuses keywords names them."""
        try:
            signature = inspect.signature(factory, follow_wrapped=False)
        except (TypeError, ValueError):  # no signature to read (a builtin): the call says it
            return
        try:
            signature.bind_partial(scenario)
        except TypeError as exc:
            raise ValueError(
                f"policy {self.id!r}: its factory cannot be called as factory(scenario, **kwargs) ({exc})"
            ) from None
        try:
            signature.bind(scenario, **merged)
        except TypeError as exc:
            if "missing" in str(exc):
                raise ValueError(f"policy {self.id!r}: its factory needs more arguments ({exc}); give them as "
                                 f"{self.id}:name=value") from None  # fmt: skip
            raise ValueError(f"policy {self.id!r}: bad keyword arguments {given} ({exc})") from None


registry: dict[str, PolicySpec] = {}
_plugins_loaded = False


def load_entry_point(entry_point: EntryPoint) -> Factory:
    """The callable that ``"module:attr"`` names (importing ``module``), or ``entry_point`` itself."""
    if callable(entry_point):
        return entry_point
    if not isinstance(entry_point, str) or entry_point.count(":") != 1:
        raise ValueError(f"an entry point must be 'module:attr' or a callable, got {entry_point!r}")
    module_name, _, attr = entry_point.partition(":")
    if not module_name or not attr:
        raise ValueError(f"an entry point must be 'module:attr', got {entry_point!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"entry point {entry_point!r}: cannot import {module_name!r} ({exc})") from exc
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise ValueError(f"entry point {entry_point!r}: {module_name!r} has no attribute {attr!r}")
        target = getattr(target, part)
    if not callable(target):
        raise ValueError(f"entry point {entry_point!r} is not callable (a {type(target).__name__})")
    return target


def register(
    id: str,
    entry_point: EntryPoint,
    *,
    params: Mapping[str, EntryPoint] | None = None,
    context: Sequence[str] = (),
    variants: EntryPoint | None = None,
    missing: EntryPoint | None = None,
    description: str = "",
    listed: bool = True,
    **kwargs: Any,
) -> None:
    """Register policy ``id``: ``make(id, scenario, **kw)`` calls ``entry_point`` as
    ``factory(scenario, **{**kwargs, **kw})``. See ``PolicySpec`` for the other fields.

    An id already registered is replaced with a warning, as Gymnasium does for envs. ValueError
    for a malformed id, a family whose placeholders and ``params`` differ, or an unknown context.
    """
    if not isinstance(id, str) or not id or id != id.strip() or any(c in id for c in " ,="):
        raise ValueError(f"a policy id must be a non-empty string without spaces, commas or '=', got {id!r}")
    placeholders = _PLACEHOLDER.findall(id)
    params = dict(params or {})
    if set(placeholders) != set(params) or len(placeholders) != len(set(placeholders)):
        raise ValueError(f"policy family {id!r}: its placeholders {placeholders} and params {sorted(params)} differ")
    unknown = sorted(set(context) - set(CONTEXT))
    if unknown:
        raise ValueError(f"policy {id!r}: unknown context {unknown}; an evaluator hands only {list(CONTEXT)}")
    if id in registry:
        warnings.warn(f"policy {id!r} is registered already; overriding it", stacklevel=2)
    registry[id] = PolicySpec(
        id, entry_point, dict(kwargs), params, tuple(context), variants, missing, description, listed and not params
    )


def _load_plugins() -> None:
    """Every ``pushenv.policies`` entry point of the installed packages, called once (each
    registers its ids); a plugin that fails is reported as a warning, the others still load."""
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for plugin in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            plugin.load()()
        except Exception as exc:  # a broken plugin must not take the others down
            warnings.warn(f"policy plugin {plugin.name!r} ({plugin.value}) failed to load: {exc}", stacklevel=2)


def _pattern(family: str) -> re.Pattern[str]:
    parts = _PLACEHOLDER.split(family)  # text, name, text, name, ..., text
    regex = "".join(re.escape(p) if i % 2 == 0 else f"(?P<{p}>.*?)" for i, p in enumerate(parts))
    return re.compile(regex)


def _is_model_file(name: str) -> bool:
    return name.endswith(".zip") or Path(name).is_file()


def spec(id: str) -> PolicySpec:
    """The spec that builds ``id``: a registered id, a member of a family (its placeholders
    parsed into ``kwargs``), or ``module:attr`` (a factory of one's own). ValueError otherwise,
    with the close matches among the registered ids, or why the name is no valid member of the
    family it looks like."""
    if not isinstance(id, str) or not id:
        raise ValueError(f"a policy id must be a non-empty string, got {id!r}")
    _load_plugins()
    found = registry.get(id)
    if found is not None and not found.is_family:
        return found
    refusals: list[tuple[int, str]] = []
    for family in registry.values():
        if not family.is_family:
            continue
        match = _pattern(family.id).fullmatch(id)
        if match is None:
            continue
        try:
            parsed = {key: load_entry_point(family.params[key])(text) for key, text in match.groupdict().items()}
        except ValueError as exc:
            literal = len(_PLACEHOLDER.sub("", family.id))  # the family that matched most of the name says why
            refusals.append((literal, f"policy {id!r}: not a valid name of the form {family.id} ({exc})"))
            continue
        return replace(family, id=id, kwargs={**family.kwargs, **parsed}, params={}, family=family.id)
    if refusals:
        raise ValueError(max(refusals, key=lambda r: r[0])[1])
    if ":" in id and not _is_model_file(id):
        return PolicySpec(id, id, description="a factory of one's own: module:attr(scenario, **kwargs)", own=True)
    close = difflib.get_close_matches(id, list(registry), n=3)
    hint = f" Did you mean {' or '.join(map(repr, close))}?" if close else ""
    families = [f.id for f in registry.values() if f.is_family]
    raise ValueError(
        f"unknown policy {id!r}.{hint} Registered: {ids()}; families: {families}; "
        "or a model file (.zip), or module:attr for a factory of one's own"
    )


def make(id: str, scenario: str = "paper", **kwargs: Any) -> Any:
    """The policy ``id`` on ``scenario`` (``spec(id).make(scenario, **kwargs)``)."""
    return spec(id).make(scenario, **kwargs)


def check(id: str, scenario: str, models_dir: Any = None) -> str | None:
    """Why ``id`` cannot run on ``scenario`` (a bad id, or its spec's ``missing`` says so), in a
    message that names it, else None; nothing is built."""
    try:
        found = spec(id)
    except ValueError as exc:
        return str(exc)
    why = found.why_not(scenario, models_dir)
    return None if why is None else f"{id!r}: {why}"


def variants(id: str, scenario: str, models_dir: Any = None) -> list[str] | None:
    """The ids a comparison runs in ``id``'s place (an agent's training seeds), or None if it runs as itself."""
    found = spec(id)
    if found.variants is None:
        return None
    return list(load_entry_point(found.variants)(scenario, models_dir, **found.kwargs))


def ids(scenario: str | None = None, models_dir: Any = None) -> list[str]:
    """The listed ids, in registration order; with ``scenario``, those that can run on it now."""
    _load_plugins()
    listed = [s.id for s in registry.values() if s.listed and not s.is_family]
    if scenario is None:
        return listed
    return [i for i in listed if check(i, scenario, models_dir) is None]


def pprint_registry(file: Any = None) -> None:
    """Print every registered id and family with its entry point and description."""
    _load_plugins()
    out = file or sys.stdout
    width = max((len(s.id) for s in registry.values()), default=0)
    for s in registry.values():
        where = s.entry_point if isinstance(s.entry_point, str) else getattr(s.entry_point, "__qualname__", "?")
        extra = f"  {dict(s.kwargs)}" if s.kwargs else ""
        print(f"{s.id:<{width}}  {where}{extra}" + (f"  -- {s.description}" if s.description else ""), file=out)


def _straight(scenario: str) -> StraightPolicy:
    del scenario  # acts the same on every scenario
    return StraightPolicy()


register("straight", _straight, description="baseline: always straight ahead")
