"""A training sweep's grid: algorithm x training scenario x seed x hyperparameter values.

``Grid`` is what a sweep was asked, stored in ``<sweep>/sweep.json`` so that the same folder is
never continued with another grid (``Grid.differing_keys``: the order of an axis's values makes no
other grid); ``Grid.trials()`` lists its trials in a fixed order, each with a folder name
(``Trial.id``) that says what it is: ``ppo-paper-seed0-n_steps=64``. A name longer than a file
name may be (``MAX_ID_LENGTH``) is cut, and ends in a hash of the whole name instead.

A hyperparameter axis is ``NAME=VALUE`` given once per value (``n_steps=64 n_steps=128``); it
applies to every algorithm whose config (``pushenv_agents.config.PPOConfig`` / ``DQNConfig``) has that
field, the others run without it. The same keys can come from a JSON or TOML file
(``--grid FILE``), where ``hp`` maps each name to a list of values.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pushenv.io import JSON_MAX_DEPTH, nested_deeper_than, parse_json, read_bounded
from pushenv.scenarios import SCENARIOS
from pushenv_agents.config import MAX_SEED

from .trial import ALGORITHMS, hyperparameter_defaults

GRID_MAX_BYTES = 2**20  # a grid file: a few keys and their values
MAX_ID_LENGTH = 255  # a trial's folder name: the longest file name of common filesystems (ext4, xfs, btrfs, APFS)
ID_HASH_LENGTH = 16  # hex digits of the SHA-256 that end a name cut to MAX_ID_LENGTH
AXES = ("algos", "scenarios", "seeds", "protocols")

__all__ = ["AXES", "MAX_ID_LENGTH", "Grid", "Trial", "check_axis", "grid_from_file", "parse_hp_items"]

_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


@dataclass(frozen=True)
class Trial:
    """One training run of the grid and its evaluation."""

    algo: str
    scenario: str
    seed: int
    hp: tuple[tuple[str, Any], ...]  # (name, value) overrides of the algorithm's config, sorted by name

    @property
    def id(self) -> str:
        """The trial's folder name inside the sweep: ``<algo>-<scenario>-seed<k>[-<name>=<value>...]``.

        One longer than ``MAX_ID_LENGTH`` characters (many or long hyperparameter values) would be
        no file name: it is cut to what fits before ``-<hash>``, the first ``ID_HASH_LENGTH`` hex
        digits of the SHA-256 of the whole name (the values themselves are in the trial's
        ``config.json`` and the sweep's tables)."""
        parts = [self.algo, self.scenario, f"seed{self.seed}"]
        parts += [f"{k}={'x'.join(map(str, v)) if isinstance(v, (tuple, list)) else v}" for k, v in self.hp]
        name = re.sub(r"[^A-Za-z0-9._=-]", "_", "-".join(parts))
        if len(name) <= MAX_ID_LENGTH:
            return name
        digest = hashlib.sha256(name.encode()).hexdigest()[:ID_HASH_LENGTH]
        return f"{name[: MAX_ID_LENGTH - ID_HASH_LENGTH - 1]}-{digest}"


@dataclass(frozen=True)
class Grid:
    """The sweep's axes and the settings every trial shares."""

    algos: tuple[str, ...]
    scenarios: tuple[str, ...]
    seeds: tuple[int, ...]
    hp: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)  # name -> its values
    total_timesteps: int | None = None  # env steps per trial (None: the recipe's, agents.config.RECIPE_TIMESTEPS)
    n_envs: int | None = None  # training envs per trial (None: the recipe's)
    eval_freq: int | None = None  # env steps between the training's own evaluations (None: TrainConfig's)
    n_eval_episodes: int | None = None  # episodes per training evaluation (None: TrainConfig's)
    checkpoint_freq: int | None = None  # env steps between resumable checkpoints (None: TrainConfig's)
    protocols: tuple[str, ...] = ("paper-small", "random-small")  # evaluated after training

    def trials(self) -> list[Trial]:
        """Every trial, in a fixed order (algo, scenario, hyperparameter values, seed)."""
        defaults = {algo: hyperparameter_defaults(algo) for algo in self.algos}
        found: list[Trial] = []
        for algo in self.algos:
            names = sorted(n for n in self.hp if n in defaults[algo])
            for values in itertools.product(*(self.hp[n] for n in names)):
                for scenario in self.scenarios:
                    for seed in self.seeds:
                        found.append(Trial(algo, scenario, seed, tuple(zip(names, values))))
        order = {algo: k for k, algo in enumerate(self.algos)}
        return sorted(found, key=lambda t: (order[t.algo], self.scenarios.index(t.scenario), repr(t.hp), t.seed))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the hyperparameters sorted by name, each axis's values in the order given
        (the order of the tables); ``differing_keys`` compares two of them regardless of that order."""
        data = dataclasses.asdict(self)
        data["hp"] = {k: [list(v) if isinstance(v, tuple) else v for v in vs] for k, vs in sorted(self.hp.items())}
        for key in AXES:
            data[key] = list(data[key])
        return json.loads(json.dumps(data))

    def differing_keys(self, stored: Mapping[str, Any]) -> list[str]:
        """The keys in which ``stored`` (an ``as_dict`` read back) is another grid than this one,
        sorted; [] for a grid of the same trials, its axes' values in any order."""
        current = self.as_dict()

        def unordered(key: str, value: Any) -> Any:
            if key == "hp" and isinstance(value, dict):
                return {name: _unordered(values) for name, values in value.items()}
            return _unordered(value)

        keys = set(stored) | set(current)
        return sorted(k for k in keys if unordered(k, stored.get(k)) != unordered(k, current.get(k)))

    def check(self) -> None:
        """ValueError naming a bad axis: empty, of the wrong kind (an algorithm the sweep does not
        train, an unknown scenario, a seed outside 0..MAX_SEED), repeated (also as equal numbers,
        ``1`` and ``1.0``), an unknown hyperparameter or one with no values."""
        for key in AXES:
            check_axis(key, getattr(self, key))
        defaults: dict[str, Any] = {}
        for algo in self.algos:
            for name, default in hyperparameter_defaults(algo).items():
                defaults.setdefault(name, default)
        unknown = sorted(set(self.hp) - set(defaults))
        if unknown:
            raise ValueError(f"--hp: {unknown} is no hyperparameter of {list(self.algos)}; known: {sorted(defaults)}")
        for name, values in self.hp.items():
            if not values:
                raise ValueError(f"--hp {name}: give at least one value (an empty axis would make no trials)")
            seen = [_canonical(v, defaults[name]) for v in values]
            if len(set(seen)) != len(seen):
                raise ValueError(f"--hp {name}: a value is given twice (equal values): {list(values)}")


_AXIS_KINDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "algos": (lambda v: isinstance(v, str) and v in ALGORITHMS, f"one of {list(ALGORITHMS)}"),
    "scenarios": (lambda v: isinstance(v, str) and v in SCENARIOS, f"one of {sorted(SCENARIOS)}"),
    "seeds": (
        lambda v: isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_SEED,
        f"an integer 0..{MAX_SEED}",
    ),
    "protocols": (lambda v: isinstance(v, str), "a protocol name"),
}


def check_axis(key: str, values: Sequence[Any]) -> None:
    """ValueError naming ``--key`` if the axis ``key`` (one of ``AXES``) is empty, holds a value of
    the wrong kind or repeats one."""
    ok, kind = _AXIS_KINDS[key]
    if not values:
        raise ValueError(f"--{key}: give at least one")
    bad = [v for v in values if not ok(v)]
    if bad:
        raise ValueError(f"--{key}: {str(bad[0])[:60]!r} is not {kind}")
    if len(set(values)) != len(values):
        raise ValueError(f"--{key} repeats a value: {list(values)}")


def _unordered(value: Any) -> Any:
    """A list as the sorted JSON texts of its items (the order of an axis's values makes no other
    trials); anything else as it is."""
    if isinstance(value, list):
        return sorted(json.dumps(v, sort_keys=True) for v in value)
    return value


def _canonical(value: Any, default: Any) -> str:
    """``value`` as the training will take it, for telling equal values apart (``1`` and ``1.0``
    of a float hyperparameter are one value)."""
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(value, (list, tuple)):
        return repr(tuple(value))
    return repr(value)


def _typed(name: str, text: str, default: Any) -> Any:
    """``text`` as the type of the field's ``default``; ValueError naming ``name=text``."""
    bad = f"--hp {name}={text!r}"
    if isinstance(default, bool):
        if text.lower() not in _TRUE + _FALSE:
            raise ValueError(f"{bad}: expected true or false")
        return text.lower() in _TRUE
    try:
        if isinstance(default, int):
            number = float(text)
            if not number.is_integer():
                raise ValueError
            return int(number)
        if isinstance(default, float):
            return float(text)
        if isinstance(default, tuple):
            return tuple(int(v) for v in text.split(","))
    except ValueError:
        kind = {int: "an integer", float: "a number", tuple: "comma-separated integers like 64,64"}
        raise ValueError(f"{bad}: expected {kind[type(default)]}") from None
    return text


def parse_hp_items(items: Sequence[str], algos: Sequence[str]) -> dict[str, tuple[Any, ...]]:
    """``NAME=VALUE`` items as axes: name -> its values, typed by the first algorithm that has it."""
    defaults: dict[str, Any] = {}
    for algo in reversed(algos):
        defaults.update(hyperparameter_defaults(algo))
    axes: dict[str, list[Any]] = {}
    for item in items:
        name, sep, value = (s.strip() for s in item.partition("="))
        if not sep or not name or not value:
            raise ValueError(f"--hp {item!r}: expected NAME=VALUE, e.g. --hp n_steps=64")
        if name not in defaults:
            raise ValueError(
                f"--hp {item!r}: {name!r} is no hyperparameter of {list(algos)}; known: {sorted(defaults)}"
            )
        axes.setdefault(name, []).append(_typed(name, value, defaults[name]))
    return {name: tuple(values) for name, values in axes.items()}


def grid_from_file(path: Path) -> dict[str, Any]:
    """The keys of a JSON or TOML grid file (those of ``Grid``); ValueError naming the file if it is
    unreadable, has an unknown key, an axis (``AXES``) that is no list of valid values, or an
    ``hp`` that is no table of lists."""
    try:
        raw = read_bounded(path, GRID_MAX_BYTES, "grid file")
        if path.suffix == ".toml":
            import tomllib  # Python >= 3.11; on 3.10 a JSON grid does the same

            data = tomllib.loads(raw.decode("utf-8"))
            if nested_deeper_than(data, JSON_MAX_DEPTH):
                raise ValueError(f"nested deeper than {JSON_MAX_DEPTH} levels")
        else:
            data = parse_json(raw, path)
    except RecursionError:
        raise ValueError(f"--grid {path}: cannot read it (nested deeper than {JSON_MAX_DEPTH} levels)") from None
    except (OSError, ValueError) as exc:  # CorruptFileError is a ValueError
        raise ValueError(f"--grid {path}: cannot read it ({str(exc)[:300]})") from None
    if not isinstance(data, dict):
        raise ValueError(f"--grid {path}: expected a table of grid keys, got {type(data).__name__}")
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(Grid)})
    if unknown:
        raise ValueError(
            f"--grid {path}: unknown key(s) {unknown}; known: {[f.name for f in dataclasses.fields(Grid)]}"
        )
    for key in AXES:
        if key not in data:
            continue
        if not isinstance(data[key], list):
            raise ValueError(f"--grid {path}: {key} must be a list of values, got {_shown(data[key])}")
        try:
            check_axis(key, data[key])
        except ValueError as exc:
            raise ValueError(f"--grid {path}: {exc}") from None
    hp = data.get("hp", {})
    if not isinstance(hp, dict) or not all(isinstance(v, list) for v in hp.values()):
        raise ValueError(f"--grid {path}: hp must map each name to a list of values, got {_shown(hp)}")
    return data


def _shown(value: Any) -> str:
    """``value`` as JSON, cut short, for an error message."""
    return json.dumps(value, default=str)[:60]
