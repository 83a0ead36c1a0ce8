"""Loading SB3 model files without running anything they contain.

An SB3 model zip holds ``data`` (JSON; the entries SB3 could not write as JSON are cloudpickle
pickles, base64 under a ``":serialized:"`` key), the network weights and optimizer state
(``*.pth``) and two text files. Unpickling runs whatever code the pickle names, so a crafted
``data`` entry would run inside ``SB3.load`` before any check. Nothing here unpickles:

- ``data`` is read as JSON; every serialized entry is replaced through SB3's ``custom_objects``
  (which SB3 then uses instead of unpickling) by a stand-in built here: the spaces are the env's
  (after checking the JSON description SB3 writes beside each pickle against them), the policy
  class is one of ``pushenv_agents.extractor``'s and the buffer classes SB3's (each identified by
  reading, not running, the pickle: it must be a bare reference to a class of that fixed list),
  the schedules are rebuilt from the plain JSON values (or the run's configuration), the policy
  keyword arguments from the JSON description SB3 writes beside their pickle (an activation
  class only from a fixed list, by name), and the
  transient training state (last observations, episode-info buffers) is left empty, as SB3
  itself resets it before training;
- a serialized entry that has no stand-in is refused (``CorruptFileError`` naming the file and
  the entry), never unpickled;
- the ``*.pth`` members are read by SB3 with ``torch.load(weights_only=True)`` (tensors only).

A model that does not fit the env (another observation or action space) is a ``ValueError``
naming the file, before any network is built.
"""

from __future__ import annotations

import base64
import binascii
import json
import pickletools
import re
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from pushenv.io import CorruptFileError
from pushenv.motions import N_MOTIONS
from pushenv.observation import observation_space
from pushenv_agents.config import ALGOS, DQNConfig, TrainConfig

SERIALIZED = ":serialized:"
# The policy classes a model file may name, by (module, qualified name), and the algorithm of each.
POLICY_CLASSES = {
    ("pushenv_agents.extractor", "EgocentricActorCriticPolicy"): "ppo",
    ("pushenv_agents.extractor", "EgocentricDQNPolicy"): "dqn",
    # the same classes under the import name they had before the package was installed as pushenv_agents
    ("agents.extractor", "EgocentricActorCriticPolicy"): "ppo",
    ("agents.extractor", "EgocentricDQNPolicy"): "dqn",
}
FEATURE_POLICIES = {  # models of SB3's own MLP policies on the features, converted by agents.convert
    ("stable_baselines3.common.policies", "ActorCriticPolicy"): "ppo",
    ("stable_baselines3.dqn.policies", "DQNPolicy"): "dqn",
}
BUFFER_CLASSES = {
    "rollout_buffer_class": {("stable_baselines3.common.buffers", "RolloutBuffer")},
    "replay_buffer_class": {
        ("stable_baselines3.common.buffers", "ReplayBuffer"),
        ("stable_baselines3.common.buffers", "NStepReplayBuffer"),
    },
}
_SB3_DEFAULT = object()  # a stand-in of None: SB3 sets the entry up itself (or before training)
EMPTY_STATE = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")


RL_EXTRA = 'pip install "pushenv[rl]"'


def require_rl() -> None:
    """ImportError in one line naming the extra to install if stable-baselines3 or torch is missing."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"the agents need the rl extra (stable-baselines3, torch): {RL_EXTRA} ({exc})") from None


class FeatureFormatError(ValueError):
    """A model of SB3's plain MLP policy on the 23 features: ``python -m pushenv_agents.convert`` converts it."""


def check_zip(path: str | Path) -> None:
    """FileNotFoundError if missing; CorruptFileError if not a complete zip (truncated, altered)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"model file {str(p)!r} does not exist")
    if not zipfile.is_zipfile(p):
        raise CorruptFileError(f"{p}: not a zip archive (truncated or not an SB3 model file)")
    try:
        with zipfile.ZipFile(p) as zf:
            bad = zf.testzip()  # reads every member and checks its CRC
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise CorruptFileError(f"{p}: damaged zip archive ({exc})") from exc
    if bad is not None:
        raise CorruptFileError(f"{p}: member {bad!r} fails its CRC check; the file is corrupt")


def read_data(path: str | Path) -> dict[str, Any]:
    """The ``data`` member of a checked SB3 zip as JSON (nothing unpickled)."""
    check_zip(path)
    with zipfile.ZipFile(path) as zf:
        try:
            data = json.loads(zf.read("data").decode("utf-8"))
        except (KeyError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CorruptFileError(f"{path}: not an SB3 model (no readable 'data' member: {exc})") from exc
    if not isinstance(data, dict):
        raise CorruptFileError(f"{path}: not an SB3 model ('data' is not a JSON object)")
    return data


def is_serialized(entry: Any) -> bool:
    return isinstance(entry, dict) and SERIALIZED in entry


def global_reference(entry: Any) -> tuple[str, str] | None:
    """(module, name) if the pickle of ``entry`` is nothing but a reference to a global (a class
    pickled by name), read with ``pickletools`` without running it; else None."""
    if not is_serialized(entry) or not isinstance(entry[SERIALIZED], str):
        return None
    try:
        raw = base64.b64decode(entry[SERIALIZED].encode(), validate=True)
        ops = list(pickletools.genops(raw))
    except (binascii.Error, ValueError, EOFError, UnicodeError):
        return None
    strings: list[str] = []
    found: tuple[str, str] | None = None
    for op, arg, _ in ops:
        if op.name in ("PROTO", "FRAME", "MEMOIZE", "STOP"):
            continue
        if op.name in ("SHORT_BINUNICODE", "BINUNICODE", "UNICODE") and found is None:
            strings.append(str(arg))
        elif op.name == "STACK_GLOBAL" and found is None and len(strings) == 2:
            found = (strings[0], strings[1])
        elif op.name == "GLOBAL" and found is None and not strings:
            module, _, name = str(arg).partition(" ")
            found = (module, name)
        else:
            return None
    return found


def detect_algo(path: str | Path, data: dict[str, Any] | None = None) -> str:
    """``"ppo"`` or ``"dqn"`` from the policy class an SB3 zip names; CorruptFileError otherwise."""
    data = read_data(path) if data is None else data
    reference = global_reference(data.get("policy_class"))
    if reference in FEATURE_POLICIES:
        raise FeatureFormatError(
            f"{path}: a model of SB3's plain MLP policy on the 23 features of agents.features, which the "
            f"agents now compute inside the policy; convert it (same weights, same actions) with "
            f"python -m pushenv_agents.convert {path} NEW.zip"
        )
    if reference not in POLICY_CLASSES:
        shown = reference or json.dumps(data.get("policy_class", ""))[:120]
        raise CorruptFileError(
            f"{path}: its policy class {shown} is not one of the SB3 policies the agents load "
            f"({', '.join(f'{m}.{n}' for m, n in POLICY_CLASSES)}); not loaded"
        )
    return POLICY_CLASSES[reference]


def _described_array(text: Any) -> np.ndarray | None:
    """The numbers of SB3's JSON description of a space's bound (``str`` of the numpy array)."""
    if not isinstance(text, str):
        return None
    try:
        return np.array(text.replace("[", " ").replace("]", " ").split(), dtype=np.float64)
    except ValueError:
        return None


def _space_mismatch(entry: Any, expected: spaces.Space[Any]) -> str | None:
    """Why the JSON description of a saved space differs from ``expected`` (None: it matches)."""
    if not isinstance(entry, dict):
        return "no description"
    kind = entry.get(":type:", "")
    if isinstance(expected, spaces.Box):
        if kind != "<class 'gymnasium.spaces.box.Box'>":
            return f"a {kind or 'space of unknown type'}, not a Box"
        shape = tuple(entry.get("_shape") or ())
        if shape != expected.shape:
            return f"a Box of shape {shape}, not {expected.shape}"
        if entry.get("dtype") != str(expected.dtype):
            return f"a Box of dtype {entry.get('dtype')}, not {expected.dtype}"
        low, high = _described_array(entry.get("low")), _described_array(entry.get("high"))
        for name, saved, want in (("low", low, expected.low), ("high", high, expected.high)):
            # SB3 describes the bounds with numpy's str (8 significant digits)
            if saved is None or saved.shape != (want.size,) or not np.allclose(saved, want.ravel(), rtol=1e-7, atol=0):
                return f"a Box with other bounds ({name} {entry.get(name)!r})"
        return None
    if isinstance(expected, spaces.Discrete):
        if kind != "<class 'gymnasium.spaces.discrete.Discrete'>":
            return f"a {kind or 'space of unknown type'}, not Discrete"
        n, start = entry.get("n"), entry.get("start", "0")
        if str(n) != str(int(expected.n)) or str(start) != str(int(expected.start)):
            return f"Discrete({n}, start={start}), not Discrete({int(expected.n)})"
        return None
    return f"an unsupported space ({expected})"


def check_spaces(
    path: str | Path, data: dict[str, Any], observation: spaces.Space[Any], action: spaces.Space[Any]
) -> None:
    """ValueError naming ``path`` unless the saved observation and action spaces are the expected ones."""
    for key, expected, what in (("observation_space", observation, "observes"), ("action_space", action, "acts in")):
        why = _space_mismatch(data.get(key), expected)
        if why is not None:
            raise ValueError(
                f"{path}: the model does not fit the env: it {what} {why} (expected {expected}); "
                "it was not trained by agents.train on pushenv"
            )


MAX_LAYERS, MAX_WIDTH = 8, 4096  # bounds on a file's network: building it allocates before any weight is read
POLICY_KWARGS = {"net_arch", "optimizer_kwargs", "activation_fn"}  # what agents.config ever sets
ACTIVATIONS = {  # the activation classes a file may name (as SB3 describes a class: its str), by torch.nn name
    "<class 'torch.nn.modules.activation.ReLU'>": "ReLU",
    "<class 'torch.nn.modules.activation.Tanh'>": "Tanh",
}


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a file's entries may be any length)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _read_policy_kwargs(data: dict[str, Any]) -> tuple[dict[str, Any] | None, str]:
    """``(plain, "")`` with ``plain`` as ``plain_policy_kwargs`` returns it, or ``(None, why)``
    with ``why`` naming what in the entry is not accepted (never the pickle itself)."""
    kwargs = data.get("policy_kwargs", {})
    if not isinstance(kwargs, dict):
        return None, f"is a JSON {type(kwargs).__name__}, not an object"
    if SERIALIZED not in kwargs:  # a class cannot be plain JSON: an activation_fn here is not SB3's
        if "activation_fn" in kwargs:
            return None, f"has a plain-JSON activation_fn {_short(kwargs['activation_fn'])}"
        plain = kwargs
    else:
        described = kwargs.get(":type:")
        if described != "<class 'dict'>":
            shown = described[:60] if isinstance(described, str) else "object of no described type"
            return None, f"is a pickled {shown}, not a dict"
        plain = {k: v for k, v in kwargs.items() if k not in (":type:", SERIALIZED)}
        if "activation_fn" in plain:
            value = plain["activation_fn"]
            name = ACTIVATIONS.get(value) if isinstance(value, str) else None
            if name is None:
                return None, f"has activation_fn {_short(value)}, which is neither ReLU nor Tanh"
            plain["activation_fn"] = name
    extra = sorted(map(str, set(plain) - POLICY_KWARGS))
    if extra:
        shown = ", ".join(_short(k, 40) for k in extra[:5]) + (f" and {len(extra) - 5} more" if len(extra) > 5 else "")
        return None, f"has unexpected key(s) {shown}"
    return plain, ""


def plain_policy_kwargs(data: dict[str, Any]) -> dict[str, Any] | None:
    """``policy_kwargs`` as plain values, never unpickled: the JSON entry itself or, when SB3 had to
    pickle it (an ``activation_fn`` class inside), the JSON description SB3 writes beside the
    pickle, with ``activation_fn`` as its ``torch.nn`` name. None if it is neither, or if it holds
    a key other than ``POLICY_KWARGS``."""
    return _read_policy_kwargs(data)[0]


def check_sizes(path: str | Path, data: dict[str, Any]) -> None:
    """CorruptFileError naming ``path`` unless ``policy_kwargs`` holds only a modest ``net_arch``,
    the optimizer switch the training code sets (``optimizer_kwargs={"fused": bool}``) and a ReLU
    or Tanh ``activation_fn`` (in SB3's serialized description form)."""
    kwargs, why = _read_policy_kwargs(data)
    if kwargs is None:
        raise CorruptFileError(
            f"{path}: policy_kwargs {why}; only net_arch, optimizer_kwargs and activation_fn are accepted, "
            "and an activation_fn only in SB3's serialized description form (ReLU or Tanh); not loaded"
        )
    arch = kwargs.get("net_arch")
    optimizer = kwargs.get("optimizer_kwargs", {"fused": False})
    if not (isinstance(optimizer, dict) and set(optimizer) == {"fused"} and isinstance(optimizer["fused"], bool)):
        raise CorruptFileError(f"{path}: optimizer_kwargs other than fused ({optimizer!r:.120}); not loaded")
    layers: list[Any] = list(arch.values()) if isinstance(arch, dict) else [] if arch is None else [arch]
    for layer in layers:
        ok = isinstance(layer, list) and len(layer) <= MAX_LAYERS
        if not (ok and all(isinstance(n, int) and not isinstance(n, bool) and 0 < n <= MAX_WIDTH for n in layer)):
            raise CorruptFileError(
                f"{path}: net_arch {arch!r:.120} is not at most {MAX_LAYERS} layers of 1..{MAX_WIDTH} units; not loaded"
            )


def _constant(entry: Any) -> float | None:
    """The value of a saved ``FloatSchedule(ConstantSchedule(val=x))``, from its JSON description."""
    if not isinstance(entry, dict):
        return None
    match = re.fullmatch(r"ConstantSchedule\(val=([-+0-9.eE]+|inf)\)", str(entry.get("value_schedule", "")))
    return float(match.group(1)) if match else None


def stand_ins(
    data: dict[str, Any],
    algo: str,
    observation: spaces.Space[Any],
    action: spaces.Space[Any],
    config: TrainConfig | None,
) -> dict[str, Callable[[], Any]]:
    """{entry: a function making its stand-in, or None if ``data`` gives no safe way to make it}."""
    from stable_baselines3.common.utils import FloatSchedule, LinearSchedule

    from pushenv_agents.extractor import POLICIES

    hyper = config.hyper if config is not None else None

    def learning_rate() -> Any:
        value = data.get("learning_rate")
        return FloatSchedule(float(value)) if isinstance(value, (int, float)) else None

    def clip(key: str) -> Callable[[], Any]:
        def make() -> Any:
            if key == "clip_range" and hyper is not None and hasattr(hyper, "clip_range"):
                return hyper.clip_range
            return _constant(data.get(key))

        return make

    def exploration() -> Any:
        values = [data.get(k) for k in ("exploration_initial_eps", "exploration_final_eps", "exploration_fraction")]
        if not all(isinstance(v, (int, float)) for v in values):
            return None
        return LinearSchedule(float(values[0]), float(values[1]), float(values[2]))  # type: ignore[arg-type]

    def policy_kwargs() -> Any:
        plain = plain_policy_kwargs(data)  # checked by check_sizes first
        if plain is None:
            return None
        import torch.nn

        kwargs = dict(plain)
        if "activation_fn" in kwargs:
            kwargs["activation_fn"] = getattr(torch.nn, kwargs["activation_fn"])
        return kwargs

    def train_freq() -> Any:
        return hyper.train_freq if isinstance(hyper, DQNConfig) else DQNConfig().train_freq  # only used to train

    def buffer_class(key: str) -> Callable[[], Any]:
        def make() -> Any:
            if global_reference(data.get(key)) not in BUFFER_CLASSES[key]:
                return None
            n_step = global_reference(data.get(key)) == ("stable_baselines3.common.buffers", "NStepReplayBuffer")
            n_steps = data.get("n_steps", 1)
            if key == "replay_buffer_class" and (not isinstance(n_steps, int) or n_step != (n_steps > 1)):
                return None
            return _SB3_DEFAULT  # SB3 picks the same class again from n_steps

        return make

    return {
        "observation_space": lambda: observation,
        "action_space": lambda: action,
        "policy_class": lambda: POLICIES[algo],
        "lr_schedule": learning_rate,
        "clip_range": clip("clip_range"),
        "clip_range_vf": clip("clip_range_vf"),
        "exploration_schedule": exploration,
        "policy_kwargs": policy_kwargs,
        "train_freq": train_freq,
        "rollout_buffer_class": buffer_class("rollout_buffer_class"),
        "replay_buffer_class": buffer_class("replay_buffer_class"),
        **{key: lambda: _SB3_DEFAULT for key in EMPTY_STATE},
    }


def custom_objects(
    path: str | Path,
    data: dict[str, Any],
    algo: str,
    observation: spaces.Space[Any],
    action: spaces.Space[Any],
    config: TrainConfig | None = None,
) -> dict[str, Any]:
    """A stand-in for every serialized entry of ``data`` (see the module docstring); CorruptFileError
    naming the entry for one that has none."""
    makers = stand_ins(data, algo, observation, action, config)
    objects: dict[str, Any] = {}
    for key, entry in data.items():
        if not is_serialized(entry):
            continue
        value = makers[key]() if key in makers else None
        if value is None:
            kind = entry.get(":type:", "an object")
            raise CorruptFileError(
                f"{path}: its data entry {key!r} is a pickled {kind} that the agents cannot rebuild "
                "without unpickling it (which would run code from the file); not loaded"
            )
        objects[key] = None if value is _SB3_DEFAULT else value
    return objects


def load_sb3_model(
    path: str | Path,
    algo: str | None = None,
    *,
    config: TrainConfig | None = None,
    observation: spaces.Space[Any] | None = None,
    action: spaces.Space[Any] | None = None,
    **kwargs: Any,
) -> Any:
    """Load a PPO or DQN model without unpickling anything from ``path`` (module docstring).

    ``algo``: the expected algorithm (None: the one the file names). ``observation``/``action``:
    the spaces the model must have (default: the env's, ``pushenv.observation.observation_space()``
    and ``Discrete(N_MOTIONS)``). ``config``: the run's configuration, for the training-only
    entries of a model that will be trained further. ``kwargs`` go to ``SB3.load`` (``env``, ...).
    """
    require_rl()
    from stable_baselines3 import DQN, PPO

    data = read_data(path)
    found = detect_algo(path, data)
    if algo is not None and algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if algo is not None and found != algo:
        raise ValueError(f"{path}: a {found.upper()} model, not {algo.upper()}")
    observation = observation_space() if observation is None else observation
    action = spaces.Discrete(N_MOTIONS) if action is None else action
    check_spaces(path, data, observation, action)
    check_sizes(path, data)
    objects = custom_objects(path, data, found, observation, action, config)
    cls = PPO if found == "ppo" else DQN
    try:
        return cls.load(str(path), device="cpu", custom_objects=objects, **kwargs)
    except Exception as exc:  # torch and key errors from a damaged or foreign file
        raise CorruptFileError(
            f"{path}: cannot load as an SB3 {found.upper()} model ({type(exc).__name__}: {exc})"
        ) from exc


def load_model(path: Path) -> Any:
    """A model of ``pushenv_agents.train`` for prediction (the errors of ``load_sb3_model``).

    A DQN gets a one-transition replay buffer: prediction never uses it, and the file's
    ``buffer_size`` (300 000 for the shipped models, 48 MB) then costs nothing.
    """
    kwargs: dict[str, Any] = {"buffer_size": 1} if detect_algo(path) == "dqn" else {}
    return load_sb3_model(path, **kwargs)
