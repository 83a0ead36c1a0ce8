"""Loading SB3 model files without running anything they contain.

An SB3 model zip holds ``data`` (JSON; the entries SB3 could not write as JSON are cloudpickle
pickles, base64 under a ``":serialized:"`` key), the network weights and optimizer state
(``*.pth``) and two text files. Unpickling runs whatever code the pickle names, so a crafted
``data`` entry would run inside ``SB3.load`` before any check. Nothing here unpickles, and
nothing imports a module a file names:

- ``data`` is read as JSON; every serialized entry is replaced through SB3's ``custom_objects``
  (which SB3 then uses instead of unpickling) by a stand-in built here: the spaces are the env's
  (after checking the JSON description SB3 writes beside each pickle against them), the policy
  class one of a fixed list (SB3's own policies of PPO, A2C and DQN, and
  ``pushenv_agents.extractor``'s) and the buffer classes SB3's (each identified by reading, not
  running, the pickle: it must be a bare reference to a class of that list), the schedules are
  rebuilt from the plain JSON values or the descriptions SB3 writes beside their pickles (or the
  run's configuration), the policy keyword arguments from the JSON description SB3 writes beside
  their pickle (activation and optimizer classes only from fixed lists, by name), and the
  transient training state (last observations, episode-info buffers) is left empty, as SB3
  itself resets it before training;
- a serialized entry that has no stand-in is refused (``CorruptFileError`` naming the file and
  the entry), never unpickled;
- the ``*.pth`` members are read by SB3 with ``torch.load(weights_only=True)`` (tensors only).

A model of an algorithm other than PPO, A2C and DQN (SAC, TD3, sb3-contrib's, ...) is a
``CorruptFileError`` naming the file, its algorithm (as the module of its policy class tells it,
read as above) and the algorithms the agents load. A model that does not fit the env (another
observation or action space) is a ``ValueError`` naming the file, its spaces and the env's,
before any network is built; a model of SB3's own
policy on the 23 features of ``pushenv_agents.features`` is a ``FeatureFormatError`` naming
the converter (``python -m pushenv_agents.convert``).
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import io
import json
import math
import pickletools
import random
import re
import zipfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from pushenv.io import CorruptFileError, parse_json
from pushenv.motions import N_MOTIONS
from pushenv.observation import observation_space
from pushenv_agents.config import MAX_LAYERS, MAX_WIDTH, RL_EXTRA, DQNConfig, TrainConfig

SERIALIZED = ":serialized:"
LOADABLE_ALGOS = ("ppo", "a2c", "dqn")  # SB3's algorithms of a discrete action space
ACTOR_CRITIC, Q_NETWORK = "actor-critic", "q-network"  # the two families of policy class
_AC, _DQN = "stable_baselines3.common.policies", "stable_baselines3.dqn.policies"
# The policy classes a model file may name, by (module, qualified name), and the family of each.
SB3_POLICY_CLASSES = {
    (_AC, "ActorCriticPolicy"): ACTOR_CRITIC,  # PPO's and A2C's "MlpPolicy"
    (_AC, "ActorCriticCnnPolicy"): ACTOR_CRITIC,
    (_AC, "MultiInputActorCriticPolicy"): ACTOR_CRITIC,
    (_DQN, "DQNPolicy"): Q_NETWORK,  # DQN's "MlpPolicy"
    (_DQN, "CnnPolicy"): Q_NETWORK,
    (_DQN, "MultiInputPolicy"): Q_NETWORK,
}
PROJECT_POLICY_CLASSES = {
    ("pushenv_agents.extractor", "EgocentricActorCriticPolicy"): ACTOR_CRITIC,
    ("pushenv_agents.extractor", "EgocentricDQNPolicy"): Q_NETWORK,
    # the same classes under the import name they had before the package was installed as pushenv_agents
    ("agents.extractor", "EgocentricActorCriticPolicy"): ACTOR_CRITIC,
    ("agents.extractor", "EgocentricDQNPolicy"): Q_NETWORK,
}
POLICY_CLASSES = {**SB3_POLICY_CLASSES, **PROJECT_POLICY_CLASSES}
FEATURE_POLICIES = {  # SB3's MLP policies: on the 23 features, agents.convert converts their models
    (_AC, "ActorCriticPolicy"): ACTOR_CRITIC,
    (_DQN, "DQNPolicy"): Q_NETWORK,
}
PPO_ENTRIES = ("n_epochs", "clip_range", "batch_size")  # what a PPO saves and an A2C does not
# What sb3-contrib's TRPO saves beside SB3's own actor-critic policy class (its conjugate gradient and
# line search), which PPO and A2C never do: by them such a file is named TRPO, not taken for an A2C
TRPO_ENTRIES = ("cg_max_steps", "cg_damping", "line_search_shrinking_factor", "line_search_max_iter")
BUFFER_CLASSES = {
    "rollout_buffer_class": {("stable_baselines3.common.buffers", "RolloutBuffer")},
    "replay_buffer_class": {
        ("stable_baselines3.common.buffers", "ReplayBuffer"),
        ("stable_baselines3.common.buffers", "NStepReplayBuffer"),
    },
}
OBSERVATION_DTYPES = ("float32", "float64")  # a file's Box of the env's observation: the new default, or older
_SB3_DEFAULT = object()  # a stand-in of None: SB3 sets the entry up itself (or before training)
EMPTY_STATE = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer")
LOADABLE_TEXT = "the agents load only SB3's PPO, A2C and DQN models (of the env's discrete motions)"
# How messages name the algorithm of a model the agents do not load, by the package of its policy class's
# module: stable_baselines3.<package>.policies, sb3_contrib.<package>.policies or sb3_contrib.common.<package>.policies
# (DDPG saves TD3's policy classes; PPO and A2C save SB3's common ones); another package is named upper-cased.
OTHER_ALGORITHMS = {
    "sac": "SAC", "td3": "TD3 (or DDPG)", "qrdqn": "QR-DQN", "tqc": "TQC", "crossq": "CrossQ", "ars": "ARS",
    "ppo_mask": "MaskablePPO", "maskable": "MaskablePPO", "ppo_recurrent": "RecurrentPPO", "recurrent": "RecurrentPPO",
}  # fmt: skip
_ALGORITHM_MODULE = re.compile(r"(stable_baselines3|sb3_contrib)\.(?:common\.)?([a-z0-9_]+)\.policies")


def require_rl() -> None:
    """ImportError in one line naming the extra to install if stable-baselines3 or torch is missing."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as exc:
        raise ImportError(f"the agents need the rl extra (stable-baselines3, torch): {RL_EXTRA} ({exc})") from None


class FeatureFormatError(ValueError):
    """A model of SB3's plain MLP policy on the 23 features: ``python -m pushenv_agents.convert`` converts it."""


# -- the zip: every member bounded before it is read, read once ----------------------------------

MAX_DATA_BYTES = 8 * 2**20  # the JSON ``data`` (the shipped models': about 20 kB)
MAX_TENSOR_BYTES = 4 * 2**30  # any ``*.pth``; below it, the bound the file's own network gives (tensor_limits)
MAX_TEXT_BYTES = 64 * 2**10  # SB3's two text members
MAX_MEMBERS = 8
TENSOR_MEMBERS = ("policy.pth", "policy.optimizer.pth", "pytorch_variables.pth")
TEXT_MEMBERS = ("_stable_baselines3_version", "system_info.txt")
MEMBER_LIMITS = {"data": MAX_DATA_BYTES, **dict.fromkeys(TENSOR_MEMBERS, MAX_TENSOR_BYTES),
                 **dict.fromkeys(TEXT_MEMBERS, MAX_TEXT_BYTES)}  # fmt: skip
_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate"}  # what SB3 writes (deflate)


@dataclass(frozen=True)
class ModelFile:
    """An SB3 model zip read once, every member checked: ``data`` parsed as JSON, the rest as bytes."""

    path: Path
    data: dict[str, Any]
    members: dict[str, bytes]


def _network_parameters(data: dict[str, Any]) -> int:
    """An upper bound on the parameters of the network ``data``'s ``policy_kwargs`` asks for (its
    ``net_arch`` within MAX_LAYERS x MAX_WIDTH, else the largest allowed), twice over (actor and
    critic, or a Q-network and its target), from at most 256 features to at most 32 outputs."""
    kwargs = data.get("policy_kwargs")
    arch = kwargs.get("net_arch") if isinstance(kwargs, dict) else None
    if arch is None:
        arch = [64, 64]  # SB3's default
    layers = list(arch.values()) if isinstance(arch, dict) else [arch]
    if len(layers) == 1:
        layers = layers * 2
    total = 0
    for layer in layers:
        ok = isinstance(layer, list) and len(layer) <= MAX_LAYERS
        widths = layer if ok and all(isinstance(n, int) and 0 < n <= MAX_WIDTH for n in layer) else None
        widths = [MAX_WIDTH] * MAX_LAYERS if widths is None else widths
        sizes = [256, *widths, 32]
        total += sum((a + 1) * b for a, b in zip(sizes[:-1], sizes[1:]))
    return total


def tensor_limits(data: dict[str, Any]) -> dict[str, int]:
    """The bound in bytes of each ``*.pth`` member of a model whose ``data`` this is: float32 (or
    float64) weights of the network it asks for, its optimizer's state (at most three values per
    weight), and 1 MiB of overhead each; never above MAX_TENSOR_BYTES."""
    weights = 8 * _network_parameters(data)
    slack = 2**20
    return {
        "policy.pth": min(MAX_TENSOR_BYTES, weights + slack),
        "policy.optimizer.pth": min(MAX_TENSOR_BYTES, 3 * weights + slack),
        "pytorch_variables.pth": slack,
    }


def _read_member(path: Path, zf: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int) -> bytes:
    if info.flag_bits & 0x1:
        raise CorruptFileError(f"{path}: member {info.filename!r} is encrypted, which SB3 never writes; not loaded")
    if info.compress_type not in _METHODS:
        raise CorruptFileError(
            f"{path}: member {info.filename!r} uses zip compression method {info.compress_type}, not "
            f"{' or '.join(_METHODS.values())} (what SB3 writes); not loaded"
        )
    if info.file_size > limit:
        raise CorruptFileError(
            f"{path}: member {info.filename!r} holds {info.file_size} bytes, more than the {limit} a model "
            "file's member may (its network's size bounds its tensors); not loaded"
        )
    with zf.open(info) as fh:
        content = fh.read(limit + 1)  # never more than the bound, whatever the header says
        fh.read(1)  # at the end: the CRC is checked
    if len(content) != info.file_size:
        raise CorruptFileError(f"{path}: member {info.filename!r} is not the size its header says; the file is corrupt")
    return content


def _other_algorithm_of_zip(path: Path, zf: zipfile.ZipFile, infos: list[zipfile.ZipInfo]) -> str | None:
    """``other_algorithm`` of the zip's ``data`` member (read within its bound, as JSON); None if it
    has none, it is unreadable, or it names no algorithm the agents do not load."""
    found = [info for info in infos if info.filename == "data"]
    if len(found) != 1:
        return None
    try:
        data = parse_json(_read_member(path, zf, found[0], MAX_DATA_BYTES), f"{path} (its 'data' member)")
    except (CorruptFileError, OSError, EOFError, ValueError, zlib.error, NotImplementedError, RuntimeError):
        return None
    return other_algorithm(data) if isinstance(data, dict) else None


def read_model_file(path: str | Path) -> ModelFile:
    """FileNotFoundError if missing; CorruptFileError naming the file if it is not a complete zip
    of SB3's members (``MEMBER_LIMITS``), one of them is larger than its bound, encrypted,
    compressed other than SB3 does, fails its CRC, or ``data`` is not a JSON object (nested at
    most ``pushenv.io.JSON_MAX_DEPTH``). Each member is decompressed once, never past its bound. A
    file of members SB3 writes for another algorithm's networks (SAC's ``actor.optimizer.pth``, ...)
    is refused naming that algorithm if its ``data`` tells it (``other_algorithm``)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"model file {str(p)!r} does not exist")
    members: dict[str, bytes] = {}
    data: dict[str, Any] = {}
    try:
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            names = [info.filename for info in infos]
            unknown = [name for name in names if name not in MEMBER_LIMITS]
            if unknown or len(names) != len(set(names)) or len(names) > MAX_MEMBERS:
                other = _other_algorithm_of_zip(p, zf, infos) if unknown else None
                if other is not None:  # an SB3 model of an algorithm with other networks (SAC, TD3, ...)
                    raise CorruptFileError(f"{p}: {other}; not loaded")
                what = f"member(s) {_keys(unknown)} that SB3 does not write" if unknown else "repeated members"
                raise CorruptFileError(f"{p}: not an SB3 model file (it holds {what}); not loaded")
            infos.sort(key=lambda info: info.filename != "data")  # data first: it bounds the tensors
            limits = dict(MEMBER_LIMITS)
            for info in infos:
                members[info.filename] = _read_member(p, zf, info, limits[info.filename])
                if info.filename == "data":
                    data = parse_json(members.pop("data"), f"{p} (its 'data' member)")
                    if not isinstance(data, dict):
                        raise CorruptFileError(f"{p}: not an SB3 model ('data' is not a JSON object)")
                    limits.update(tensor_limits(data))
    except CorruptFileError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError, zlib.error,
            NotImplementedError, RuntimeError, OverflowError) as exc:  # fmt: skip
        raise CorruptFileError(f"{p}: not a complete zip archive ({type(exc).__name__}: {str(exc)[:200]})") from None
    if "data" not in names:
        raise CorruptFileError(f"{p}: not an SB3 model (no 'data' member)")
    return ModelFile(p, data, members)


def check_zip(path: str | Path) -> None:
    """The checks of ``read_model_file`` (FileNotFoundError, CorruptFileError), the content dropped."""
    read_model_file(path)


def read_data(path: str | Path) -> dict[str, Any]:
    """The ``data`` member of a checked SB3 zip as JSON (nothing unpickled)."""
    return read_model_file(path).data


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


# -- spaces --------------------------------------------------------------------------------------


def _described_array(text: Any) -> np.ndarray | None:
    """The numbers of SB3's JSON description of a space's bound (``str`` of the numpy array)."""
    if not isinstance(text, str):
        return None
    try:
        return np.array(text.replace("[", " ").replace("]", " ").split(), dtype=np.float64)
    except ValueError:
        return None


def _numbers(values: Any) -> str:
    """A bound as one short line: its numbers with 8 significant digits."""
    flat = np.asarray(values, dtype=np.float64).ravel()
    text = "[" + " ".join(f"{v:.8g}" for v in flat[:12]) + (" ..." if flat.size > 12 else "") + "]"
    return text


_CLASS_TEXT = re.compile(r"<class '([\w.]+)'>")


def describe_saved_space(entry: Any) -> str:
    """A saved space as one line, from the JSON description SB3 writes beside its pickle (not unpickled)."""
    if not isinstance(entry, dict):
        return "no space SB3 describes"
    kind = entry.get(":type:", "")
    match = _CLASS_TEXT.fullmatch(kind) if isinstance(kind, str) else None
    name = match.group(1).rsplit(".", 1)[-1] if match else "an undescribed"
    if name == "Box":
        shape = entry.get("_shape")
        shape_text = str(tuple(shape)) if isinstance(shape, list) else repr(shape)[:40]
        bounds = []
        for key in ("low", "high"):
            saved = _described_array(entry.get(key))
            bounds.append(_numbers(saved) if saved is not None else repr(entry.get(key))[:60])
        return f"Box(shape {shape_text}, {str(entry.get('dtype'))[:20]}, low {bounds[0]}, high {bounds[1]})"
    if name == "Discrete":
        n, start = str(entry.get("n"))[:20], str(entry.get("start", "0"))[:20]
        return f"Discrete({n})" if start == "0" else f"Discrete({n}, start={start})"
    return f"{name} space"


def describe_space(space: spaces.Space[Any]) -> str:
    """``space`` as one line, in the form of ``describe_saved_space``."""
    if isinstance(space, spaces.Box):
        return f"Box(shape {space.shape}, {space.dtype}, low {_numbers(space.low)}, high {_numbers(space.high)})"
    if isinstance(space, spaces.Discrete):
        n, start = int(space.n), int(space.start)
        return f"Discrete({n})" if start == 0 else f"Discrete({n}, start={start})"
    return str(space)


def _space_mismatch(entry: Any, expected: spaces.Space[Any], dtypes: tuple[str, ...] | None = None) -> str | None:
    """Why the JSON description of a saved space differs from ``expected`` (None: it matches).
    ``dtypes``: the dtypes a Box may have (default: ``expected``'s)."""
    if not isinstance(entry, dict):
        return "no description"
    kind = entry.get(":type:", "")
    if isinstance(expected, spaces.Box):
        if kind != "<class 'gymnasium.spaces.box.Box'>":
            return "not a Box"
        shape = entry.get("_shape")
        if not isinstance(shape, list) or tuple(shape) != expected.shape:
            return "another shape"
        allowed = (str(expected.dtype),) if dtypes is None else dtypes
        if entry.get("dtype") not in allowed:
            return f"dtype {str(entry.get('dtype'))[:20]}, not {' or '.join(allowed)}"
        low, high = _described_array(entry.get("low")), _described_array(entry.get("high"))
        for name, saved, want in (("low", low, expected.low), ("high", high, expected.high)):
            # SB3 describes the bounds with numpy's str (8 significant digits); float32 rounds pi
            if saved is None or saved.shape != (want.size,) or not np.allclose(saved, want.ravel(), rtol=1e-7, atol=0):
                return f"other bounds ({name})"
        return None
    if isinstance(expected, spaces.Discrete):
        if kind != "<class 'gymnasium.spaces.discrete.Discrete'>":
            return "not Discrete"
        n, start = entry.get("n"), entry.get("start", "0")
        if str(n) != str(int(expected.n)) or str(start) != str(int(expected.start)):
            return "another number of actions" if str(start) == str(int(expected.start)) else "another start"
        return None
    return f"an unsupported space ({expected})"


def check_spaces(
    path: str | Path,
    data: dict[str, Any],
    observation: spaces.Space[Any],
    action: spaces.Space[Any],
    dtypes: tuple[str, ...] | None = None,
) -> str | None:
    """ValueError naming ``path``, the file's spaces and the expected ones unless the saved
    observation and action spaces are ``observation`` and ``action`` (a Box observation of one of
    ``dtypes``, default its own dtype). Returns the saved observation's dtype (None if not a Box)."""
    for key, expected, what in (("observation_space", observation, "observes"), ("action_space", action, "acts in")):
        allowed = dtypes if key == "observation_space" else None
        why = _space_mismatch(data.get(key), expected, allowed)
        if why is not None:
            also = f" (a file may hold it as {' or '.join(allowed)})" if allowed and len(allowed) > 1 else ""
            raise ValueError(
                f"{path}: the model does not fit the env: it {what} {describe_saved_space(data.get(key))} ({why}), "
                f"but the env gives {describe_space(expected)}{also}; a model file must be trained on the env's own "
                "observation and motions"
            )
    dtype = data["observation_space"].get("dtype") if isinstance(observation, spaces.Box) else None
    return str(dtype) if dtype is not None else None


def observes_features(data: dict[str, Any]) -> bool:
    """Whether the file's observation space is the 23 features' Box (``pushenv_agents.features``)."""
    from pushenv_agents.features import feature_space

    return _space_mismatch(data.get("observation_space"), feature_space()) is None


def observes_env(data: dict[str, Any]) -> bool:
    """Whether the file's observation space is the env's Box (float32 or float64)."""
    return _space_mismatch(data.get("observation_space"), observation_space(), OBSERVATION_DTYPES) is None


# -- the algorithm -------------------------------------------------------------------------------


def _policy_class_list() -> str:
    sb3 = ", ".join(name for _, name in SB3_POLICY_CLASSES)
    return f"SB3's {sb3}, and pushenv_agents.extractor's EgocentricActorCriticPolicy, EgocentricDQNPolicy"


def other_algorithm(data: dict[str, Any]) -> str | None:
    """What a model of an algorithm the agents do not load is, in words ("an SB3 SAC model (its policy
    class stable_baselines3.sac.policies.SACPolicy); the agents load only ..."), from the module of
    the policy class its ``data`` names: the bare class reference of the pickle (read with
    ``pickletools``, not run) or else the module SB3's JSON description beside it gives. None if that
    is no package of SB3's or sb3-contrib's algorithms, or one of the algorithms the agents load."""
    entry = data.get("policy_class")
    reference = global_reference(entry)
    if reference is None and isinstance(entry, dict) and isinstance(entry.get("__module__"), str):
        reference = (entry["__module__"], "")
    if reference is None or reference in POLICY_CLASSES:
        return None
    match = _ALGORITHM_MODULE.fullmatch(reference[0])
    if match is None:
        return None
    library, package = match.groups()
    if package == "common" or (library == "stable_baselines3" and package in LOADABLE_ALGOS):
        return None
    name = OTHER_ALGORITHMS.get(package, package.upper())
    kind = f"an SB3 {name}" if library == "stable_baselines3" else f"an sb3-contrib {name}"
    shown = ".".join(part for part in reference if part)[:120]
    return f"{kind} model (its policy class {shown}); {LOADABLE_TEXT}"


def detect_algo(path: str | Path, data: dict[str, Any] | None = None) -> str:
    """``"ppo"``, ``"a2c"`` or ``"dqn"`` from the policy class an SB3 zip names (on the fixed
    list) and, for an actor-critic policy, the entries only PPO saves (and those only TRPO saves,
    refused naming it). ``FeatureFormatError`` for
    a model on the 23 features (by its observation space), CorruptFileError otherwise (naming the
    file's algorithm for a model of another one, ``other_algorithm``)."""
    data = read_data(path) if data is None else data
    if observes_features(data):
        raise FeatureFormatError(
            f"{path}: a model on the 23 features of pushenv_agents.features (its observation space), which the "
            f"agents now compute inside the policy; convert it (same weights, same actions) with "
            f"python -m pushenv_agents.convert {path} NEW.zip"
        )
    reference = global_reference(data.get("policy_class"))
    family = POLICY_CLASSES.get(reference) if reference is not None else None
    if family is None:
        other = other_algorithm(data)
        if other is not None:
            raise CorruptFileError(f"{path}: {other}; not loaded")
        shown = reference or json.dumps(data.get("policy_class", ""))[:120]
        raise CorruptFileError(
            f"{path}: its policy class {shown} is not one of the policies the agents load ({_policy_class_list()}); "
            "not loaded"
        )
    if family == Q_NETWORK:
        return "dqn"
    trpo = [key for key in TRPO_ENTRIES if key in data]
    if trpo:
        raise CorruptFileError(
            f"{path}: an sb3-contrib TRPO model (its entries {', '.join(trpo)}, with SB3's actor-critic policy "
            f"class); {LOADABLE_TEXT}; not loaded"
        )
    present = [key for key in PPO_ENTRIES if key in data]
    if len(present) not in (0, len(PPO_ENTRIES)):
        missing = [key for key in PPO_ENTRIES if key not in data]
        raise CorruptFileError(
            f"{path}: an actor-critic model with PPO's entries {present} but not {missing}: neither PPO nor A2C; "
            "not loaded"
        )
    return "ppo" if present else "a2c"


# -- policy_kwargs ---------------------------------------------------------------------------------

# MAX_LAYERS, MAX_WIDTH (pushenv_agents.config): bounds on a file's network, as building it allocates
# before any weight is read
# The activation classes a file may name (as SB3 describes a class: its str), by torch.nn name.
ACTIVATION_NAMES = (
    "ReLU", "Tanh", "ELU", "LeakyReLU", "GELU", "SiLU", "Mish", "SELU", "CELU", "Sigmoid", "Softplus", "Hardswish",
)  # fmt: skip
ACTIVATIONS = {f"<class 'torch.nn.modules.activation.{name}'>": name for name in ACTIVATION_NAMES}
# The optimizer classes a file may name, by torch.optim name, with the keyword arguments each takes
# (SB3 passes the learning rate itself; every value a plain bool, number or None, betas two numbers).
_COMMON_OPTIMIZER_ARGS = ("weight_decay", "foreach", "maximize", "capturable", "differentiable")
OPTIMIZER_ARGS = {
    "Adam": ("betas", "eps", "amsgrad", "fused", "decoupled_weight_decay", *_COMMON_OPTIMIZER_ARGS),
    "AdamW": ("betas", "eps", "amsgrad", "fused", *_COMMON_OPTIMIZER_ARGS),
    "RMSprop": ("alpha", "eps", "momentum", "centered", *_COMMON_OPTIMIZER_ARGS),
    "SGD": ("momentum", "dampening", "nesterov", "fused", *_COMMON_OPTIMIZER_ARGS),
}
OPTIMIZERS = {
    "<class 'torch.optim.adam.Adam'>": "Adam",
    "<class 'torch.optim.adamw.AdamW'>": "AdamW",
    "<class 'torch.optim.rmsprop.RMSprop'>": "RMSprop",
    "<class 'torch.optim.sgd.SGD'>": "SGD",
}
CLASS_KWARGS = {"activation_fn": ACTIVATIONS, "optimizer_class": OPTIMIZERS}  # classes, by name from a fixed list
# The keyword arguments of SB3's policies a file's policy_kwargs may hold, per family of policy
# class: the plain-valued ones (features extractors and their arguments are classes and objects).
_BOOL_KWARGS = {
    ACTOR_CRITIC: ("ortho_init", "full_std", "use_expln", "squash_output", "share_features_extractor"),
    Q_NETWORK: (),
}
_NUMBER_KWARGS = {ACTOR_CRITIC: ("log_std_init",), Q_NETWORK: ()}
POLICY_KWARGS = {
    family: ("net_arch", "activation_fn", "normalize_images", "optimizer_class", "optimizer_kwargs",
             *_BOOL_KWARGS[family], *_NUMBER_KWARGS[family])
    for family in (ACTOR_CRITIC, Q_NETWORK)
}  # fmt: skip


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a file's entries may be any length)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _keys(keys: list[str]) -> str:
    return ", ".join(_short(k, 40) for k in keys[:5]) + (f" and {len(keys) - 5} more" if len(keys) > 5 else "")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _net_arch_problem(arch: Any, family: str) -> str | None:
    if arch is None:
        return None
    if isinstance(arch, dict) and family == ACTOR_CRITIC:
        if not set(arch) <= {"pi", "vf"}:
            return f"has net_arch {_short(arch, 120)}, whose keys are not pi and vf"
        layers = list(arch.values())
    else:
        layers = [arch]
    for layer in layers:
        ok = isinstance(layer, list) and len(layer) <= MAX_LAYERS
        if not (ok and all(isinstance(n, int) and not isinstance(n, bool) and 0 < n <= MAX_WIDTH for n in layer)):
            return f"has net_arch {_short(arch, 120)}, which is not at most {MAX_LAYERS} layers of 1..{MAX_WIDTH} units"
    return None


def _optimizer_kwargs_problem(value: Any, optimizer: str) -> str | None:
    if not isinstance(value, dict):
        return f"has optimizer_kwargs {_short(value)}, which is not an object"
    unknown = sorted(map(str, set(value) - set(OPTIMIZER_ARGS[optimizer])))
    if unknown:
        return f"has optimizer_kwargs key(s) {_keys(unknown)}, which torch.optim.{optimizer} does not take from SB3"
    for key, item in value.items():
        if key == "betas":
            ok = isinstance(item, list) and len(item) == 2 and all(_is_number(b) for b in item)
        else:
            ok = item is None or isinstance(item, bool) or _is_number(item)
        if not ok:
            return f"has optimizer_kwargs {key} = {_short(item)}, which is not a plain bool or number"
    return None


def _read_policy_kwargs(data: dict[str, Any], family: str) -> tuple[dict[str, Any] | None, str]:
    """``(plain, "")`` with ``plain`` as ``plain_policy_kwargs`` returns it, or ``(None, why)``
    with ``why`` naming what in the entry is not accepted (never the pickle itself)."""
    kwargs = data.get("policy_kwargs", {})
    if not isinstance(kwargs, dict):
        return None, f"is a JSON {type(kwargs).__name__}, not an object"
    if SERIALIZED not in kwargs:  # a class cannot be plain JSON: a class entry here is not SB3's
        classes = sorted(key for key in CLASS_KWARGS if key in kwargs)
        if classes:
            return None, f"has a plain-JSON {classes[0]} {_short(kwargs[classes[0]])} (SB3 pickles a class)"
        plain = dict(kwargs)
    else:
        described = kwargs.get(":type:")
        if described != "<class 'dict'>":
            shown = described[:60] if isinstance(described, str) else "object of no described type"
            return None, f"is a pickled {shown}, not a dict"
        plain = {k: v for k, v in kwargs.items() if k not in (":type:", SERIALIZED)}
        for key, names in CLASS_KWARGS.items():
            if key in plain:
                value = plain[key]
                name = names.get(value) if isinstance(value, str) else None
                if name is None:
                    return None, f"has {key} {_short(value)}, which is not one of torch's {', '.join(names.values())}"
                plain[key] = name
    extra = sorted(map(str, set(plain) - set(POLICY_KWARGS[family])))
    if extra:
        return None, f"has unexpected key(s) {_keys(extra)}"
    for key in _BOOL_KWARGS[family] + ("normalize_images",):
        if key in plain and not isinstance(plain[key], bool):
            return None, f"has {key} {_short(plain[key])}, not a bool"
    for key in _NUMBER_KWARGS[family]:
        if key in plain and not _is_number(plain[key]):
            return None, f"has {key} {_short(plain[key])}, not a finite number"
    problem = _net_arch_problem(plain.get("net_arch"), family)
    if problem is None and "optimizer_kwargs" in plain:
        problem = _optimizer_kwargs_problem(plain["optimizer_kwargs"], plain.get("optimizer_class", "Adam"))
    if problem is not None:
        return None, problem
    return plain, ""


def plain_policy_kwargs(data: dict[str, Any], family: str = ACTOR_CRITIC) -> dict[str, Any] | None:
    """``policy_kwargs`` as plain values, never unpickled: the JSON entry itself or, when SB3 had to
    pickle it (a class inside), the JSON description SB3 writes beside the pickle, with
    ``activation_fn``/``optimizer_class`` as their ``torch.nn``/``torch.optim`` names. None if it
    is neither, or if it holds anything ``check_policy_kwargs`` refuses."""
    return _read_policy_kwargs(data, family)[0]


def check_policy_kwargs(path: str | Path, data: dict[str, Any], algo: str) -> dict[str, Any]:
    """``plain_policy_kwargs`` of ``data``, or CorruptFileError naming ``path`` and what in
    ``policy_kwargs`` is not accepted: a key other than ``POLICY_KWARGS`` of the algorithm's
    policies, a value that is not plain (a bool, a finite number; ``optimizer_kwargs`` of plain
    values the optimizer takes), a ``net_arch`` beyond ``MAX_LAYERS`` x ``MAX_WIDTH``, a class not
    on ``ACTIVATIONS``/``OPTIMIZERS``."""
    family = Q_NETWORK if algo == "dqn" else ACTOR_CRITIC
    kwargs, why = _read_policy_kwargs(data, family)
    if kwargs is None:
        raise CorruptFileError(
            f"{path}: policy_kwargs {why}; a {algo.upper()} file's policy_kwargs may hold only "
            f"{', '.join(POLICY_KWARGS[family])} with plain values (activation_fn and optimizer_class only in "
            "SB3's serialized description form, by name from fixed lists); not loaded"
        )
    return kwargs


# -- the entries a file may hold -------------------------------------------------------------------
# SB3 copies every ``data`` entry onto the model (``model.__dict__.update``) and makes an env of a
# string ``env`` (gym.make imports the module it names): only these entries are loaded, each
# checked against its kind; any other entry refuses the file, naming it.

_MAX_INT = 2**62


def _int(low: int = 0, high: int = _MAX_INT) -> Callable[[Any], bool]:
    return lambda v: isinstance(v, int) and not isinstance(v, bool) and low <= v <= high


def _number(v: Any) -> bool:
    return _is_number(v) and abs(v) <= 1e300


def _bool(v: Any) -> bool:
    return isinstance(v, bool)


def _none(v: Any) -> bool:
    return v is None


def _either(*checks: Callable[[Any], bool]) -> Callable[[Any], bool]:
    return lambda v: any(check(v) for check in checks)


def _empty_list(v: Any) -> bool:
    return v == [] and isinstance(v, list)


def _empty_dict(v: Any) -> bool:
    return v == {} and isinstance(v, dict)


def _replay_kwargs(v: Any) -> bool:
    kinds = {"n_steps": _int(1, 10_000), "gamma": _number, "handle_timeout_termination": _bool}
    return isinstance(v, dict) and all(k in kinds and kinds[k](item) for k, item in v.items())


_SERIALIZED_ONLY: Callable[[Any], bool] = lambda v: False  # noqa: E731  (a stand-in or nothing)
_COUNT = _int()
# entry -> (its kind in words, the check of a plain JSON value); serialized entries go to stand_ins
_COMMON_ENTRIES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "policy_class": ("a class reference", _SERIALIZED_ONLY),
    "policy_kwargs": ("an object", lambda v: isinstance(v, dict)),  # then check_policy_kwargs
    "observation_space": ("a space", _SERIALIZED_ONLY),
    "action_space": ("a space", _SERIALIZED_ONLY),
    "verbose": ("an integer 0..2", _int(0, 2)),
    "num_timesteps": ("a count", _COUNT),
    "_total_timesteps": ("a count", _COUNT),
    "_num_timesteps_at_start": ("a count", _COUNT),
    "seed": ("null or an integer 0..2**32-1", _either(_none, _int(0, 2**32 - 1))),
    "action_noise": ("null", _none),
    "start_time": ("a number", _number),
    "learning_rate": ("a number", _number),
    "tensorboard_log": ("null or a string", _either(_none, lambda v: isinstance(v, str))),
    "_last_obs": ("null", _none),
    "_last_episode_starts": ("null", _none),
    "_last_original_obs": ("null", _none),
    "_episode_num": ("a count", _COUNT),
    "use_sde": ("a bool", _bool),
    "sde_sample_freq": ("an integer >= -1", _int(-1)),
    "_current_progress_remaining": ("a number", _number),
    "_stats_window_size": ("an integer 1..10**6", _int(1, 10**6)),
    "ep_info_buffer": ("null", _none),
    "ep_success_buffer": ("null", _none),
    "_n_updates": ("a count", _COUNT),
    "n_envs": ("an integer >= 1", _int(1)),
    "lr_schedule": ("a number", _number),
}
_ON_POLICY_ENTRIES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "n_steps": ("an integer >= 1", _int(1)),
    **{key: ("a number", _number) for key in ("gamma", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm")},
    "rollout_buffer_class": ("null", _none),
    "rollout_buffer_kwargs": ("an empty object", _empty_dict),
    "normalize_advantage": ("a bool", _bool),
}
_PPO_ENTRIES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    "batch_size": ("an integer >= 1", _int(1)),
    "n_epochs": ("an integer >= 1", _int(1)),
    "clip_range": ("a number", _number),
    "clip_range_vf": ("null or a number", _either(_none, _number)),
    "target_kl": ("null or a number", _either(_none, _number)),
}
_DQN_ENTRIES: dict[str, tuple[str, Callable[[Any], bool]]] = {
    **{key: ("an integer >= 1", _int(1)) for key in ("buffer_size", "batch_size", "gradient_steps")},
    "learning_starts": ("a count", _COUNT),
    "n_steps": ("an integer 1..10000", _int(1, 10_000)),
    "target_update_interval": ("an integer >= 1", _int(1)),
    "_n_calls": ("a count", _COUNT),
    **{
        key: ("a number", _number)
        for key in (
            "tau",
            "gamma",
            "max_grad_norm",
            "exploration_rate",
            "exploration_initial_eps",
            "exploration_final_eps",
            "exploration_fraction",
        )
    },  # fmt: skip
    "optimize_memory_usage": ("a bool", _bool),
    "use_sde_at_warmup": ("a bool", _bool),
    "replay_buffer_class": ("null", _none),
    "replay_buffer_kwargs": ("an object of n_steps, gamma, handle_timeout_termination", _replay_kwargs),
    "train_freq": ("a training frequency", _SERIALIZED_ONLY),
    "exploration_schedule": ("a schedule", _SERIALIZED_ONLY),
    "batch_norm_stats": ("an empty list", _empty_list),
    "batch_norm_stats_target": ("an empty list", _empty_list),
}
DATA_ENTRIES: dict[str, dict[str, tuple[str, Callable[[Any], bool]]]] = {
    "ppo": {**_COMMON_ENTRIES, **_ON_POLICY_ENTRIES, **_PPO_ENTRIES},
    "a2c": {**_COMMON_ENTRIES, **_ON_POLICY_ENTRIES},
    "dqn": {**_COMMON_ENTRIES, **_DQN_ENTRIES},
}
# entries SB3 writes that the loaded model never takes from a file (the model's own is used)
DROPPED_ENTRIES = ("tensorboard_log",)


def check_entries(path: str | Path, data: dict[str, Any], algo: str) -> None:
    """CorruptFileError naming ``path`` and the entry unless every entry of ``data`` is one an
    ``algo`` model of SB3 saves (``DATA_ENTRIES``) and each plain (not serialized) one is of its
    kind; serialized entries are then replaced by ``custom_objects`` or refused there."""
    allowed = DATA_ENTRIES[algo]
    unknown = [key for key in data if key not in allowed]
    if unknown:
        raise CorruptFileError(
            f"{path}: its data entr{'ies' if len(unknown) > 1 else 'y'} {_keys(unknown)} "
            f"{'are' if len(unknown) > 1 else 'is'} not one an SB3 {algo.upper()} model saves; only SB3's own "
            "entries are loaded (a file naming an env, a module or a method is refused); not loaded"
        )
    for key, entry in data.items():
        kind, check = allowed[key]
        if not is_serialized(entry) and not check(entry):
            raise CorruptFileError(f"{path}: its data entry {key!r} is {_short(entry)}, not {kind}; not loaded")


# -- stand-ins -------------------------------------------------------------------------------------

_NUMBER = r"([-+]?(?:[0-9.]+(?:[eE][-+]?[0-9]+)?|inf))"


def _schedule(entry: Any) -> Any:
    """A schedule rebuilt from plain values: a number, or the JSON description SB3 writes beside
    the pickle of a ``FloatSchedule`` of a ``ConstantSchedule`` or ``LinearSchedule`` (or of those
    two themselves). None if ``entry`` is none of these (a function: not rebuilt)."""
    from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

    if _is_number(entry):
        return FloatSchedule(float(entry))
    if not isinstance(entry, dict):
        return None
    kind = entry.get(":type:")
    values: dict[str, Any] = entry
    if kind == "<class 'stable_baselines3.common.utils.FloatSchedule'>":
        text = str(entry.get("value_schedule", ""))
        constant = re.fullmatch(rf"ConstantSchedule\(val={_NUMBER}\)", text)
        if constant:
            return FloatSchedule(ConstantSchedule(float(constant.group(1))))
        linear = re.fullmatch(rf"LinearSchedule\(start={_NUMBER}, end={_NUMBER}, end_fraction={_NUMBER}\)", text)
        if linear is None:
            return None
        values = {
            "start": float(linear.group(1)),
            "end": float(linear.group(2)),
            "end_fraction": float(linear.group(3)),
        }
        kind = "<class 'stable_baselines3.common.utils.LinearSchedule'>"
    if kind == "<class 'stable_baselines3.common.utils.ConstantSchedule'>" and _is_number(values.get("val")):
        return FloatSchedule(ConstantSchedule(float(values["val"])))
    parts = [values.get(k) for k in ("start", "end", "end_fraction")]
    if kind == "<class 'stable_baselines3.common.utils.LinearSchedule'>" and all(_is_number(v) for v in parts):
        return FloatSchedule(LinearSchedule(float(parts[0]), float(parts[1]), float(parts[2])))  # type: ignore[arg-type]
    return None


def _policy_class(reference: tuple[str, str]) -> type:
    """The class of an allowed reference, from a fixed table (nothing imported by the file's name)."""
    if reference in PROJECT_POLICY_CLASSES:
        from pushenv_agents.extractor import EgocentricActorCriticPolicy, EgocentricDQNPolicy

        return EgocentricActorCriticPolicy if PROJECT_POLICY_CLASSES[reference] == ACTOR_CRITIC else EgocentricDQNPolicy
    from stable_baselines3.common.policies import (
        ActorCriticCnnPolicy,
        ActorCriticPolicy,
        MultiInputActorCriticPolicy,
    )
    from stable_baselines3.dqn.policies import CnnPolicy, DQNPolicy, MultiInputPolicy

    table: dict[tuple[str, str], type] = {
        (_AC, "ActorCriticPolicy"): ActorCriticPolicy,
        (_AC, "ActorCriticCnnPolicy"): ActorCriticCnnPolicy,
        (_AC, "MultiInputActorCriticPolicy"): MultiInputActorCriticPolicy,
        (_DQN, "DQNPolicy"): DQNPolicy,
        (_DQN, "CnnPolicy"): CnnPolicy,
        (_DQN, "MultiInputPolicy"): MultiInputPolicy,
    }
    return table[reference]


def stand_ins(
    data: dict[str, Any],
    algo: str,
    observation: spaces.Space[Any],
    action: spaces.Space[Any],
    config: TrainConfig | None,
    for_prediction: bool = False,
) -> dict[str, Callable[[], Any]]:
    """{entry: a function making its stand-in, or None if ``data`` gives no safe way to make it},
    for the entries an ``algo`` model saves. ``for_prediction``: a learning-rate or clip-range
    schedule that cannot be rebuilt (a function) gets a constant 0 (only training reads them; the
    optimizer's state, its learning rate included, is the file's)."""
    hyper = config.hyper if config is not None else None

    def schedule(key: str, fallback: str | None = None) -> Callable[[], Any]:
        def make() -> Any:
            if key == "clip_range" and hyper is not None and hasattr(hyper, "clip_range"):
                return hyper.clip_range
            rebuilt = _schedule(data.get(key))
            if rebuilt is None and fallback is not None:
                rebuilt = _schedule(data.get(fallback))
            if rebuilt is None and for_prediction:
                from stable_baselines3.common.utils import FloatSchedule

                return FloatSchedule(0.0)
            return rebuilt

        return make

    def exploration() -> Any:
        from stable_baselines3.common.utils import LinearSchedule

        values = [data.get(k) for k in ("exploration_initial_eps", "exploration_final_eps", "exploration_fraction")]
        if not all(_is_number(v) for v in values):
            return None
        return LinearSchedule(float(values[0]), float(values[1]), float(values[2]))  # type: ignore[arg-type]

    def policy_class() -> Any:
        reference = global_reference(data.get("policy_class"))
        return _policy_class(reference) if reference in POLICY_CLASSES else None

    def policy_kwargs() -> Any:
        plain = plain_policy_kwargs(data, Q_NETWORK if algo == "dqn" else ACTOR_CRITIC)  # checked first
        if plain is None:
            return None
        import torch

        kwargs = dict(plain)
        if "activation_fn" in kwargs:
            kwargs["activation_fn"] = getattr(torch.nn, kwargs["activation_fn"])  # a name of ACTIVATION_NAMES
        if "optimizer_class" in kwargs:
            kwargs["optimizer_class"] = getattr(torch.optim, kwargs["optimizer_class"])  # a name of OPTIMIZERS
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
            return _SB3_DEFAULT  # SB3 picks the same class again (from n_steps for DQN)

        return make

    makers: dict[str, Callable[[], Any]] = {
        "observation_space": lambda: observation,
        "action_space": lambda: action,
        "policy_class": policy_class,
        "learning_rate": schedule("learning_rate"),
        "lr_schedule": schedule("lr_schedule", "learning_rate"),
        "policy_kwargs": policy_kwargs,
        **{key: lambda: _SB3_DEFAULT for key in EMPTY_STATE},
    }
    if algo == "ppo":
        makers.update(clip_range=schedule("clip_range"), clip_range_vf=schedule("clip_range_vf"))
    if algo in ("ppo", "a2c"):
        makers["rollout_buffer_class"] = buffer_class("rollout_buffer_class")
    if algo == "dqn":
        makers.update(
            exploration_schedule=exploration,
            train_freq=train_freq,
            replay_buffer_class=buffer_class("replay_buffer_class"),
        )
    return makers


def custom_objects(
    path: str | Path,
    data: dict[str, Any],
    algo: str,
    observation: spaces.Space[Any],
    action: spaces.Space[Any],
    config: TrainConfig | None = None,
    for_prediction: bool = False,
) -> dict[str, Any]:
    """A stand-in for every serialized entry of ``data`` (see the module docstring); CorruptFileError
    naming the entry for one that has none."""
    makers = stand_ins(data, algo, observation, action, config, for_prediction)
    objects: dict[str, Any] = {}
    for key, entry in data.items():
        if not is_serialized(entry):
            continue
        value = makers[key]() if key in makers else None
        if value is None:
            kind = entry.get(":type:", "an object")
            raise CorruptFileError(
                f"{path}: its data entry {key!r} is a pickled {str(kind)[:80]} that the agents cannot rebuild "
                f"for a model of {algo.upper()} without unpickling it (which would run code from the file); not loaded"
            )
        objects[key] = None if value is _SB3_DEFAULT else value
    return objects


def _rebuilt_zip(model: ModelFile, data: dict[str, Any]) -> io.BytesIO:
    """An in-memory SB3 zip of ``data`` (plain JSON, each stand-in entry a null) and the file's tensors."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("data", json.dumps(data))
        for name in TENSOR_MEMBERS:
            if name in model.members:
                zf.writestr(name, model.members[name])
    buffer.seek(0)
    return buffer


@contextlib.contextmanager
def _generators_kept() -> Iterator[None]:
    """Python's, numpy's and torch's global generators as they were, whatever runs inside (SB3 seeds
    them with a file's ``seed`` on load)."""
    import torch

    state = (random.getstate(), np.random.get_state(), torch.get_rng_state())  # noqa: NPY002
    try:
        yield
    finally:
        random.setstate(state[0])
        np.random.set_state(state[1])  # noqa: NPY002
        torch.set_rng_state(state[2])


def load_sb3_model(
    path: str | Path,
    algo: str | None = None,
    *,
    config: TrainConfig | None = None,
    observation: spaces.Space[Any] | None = None,
    action: spaces.Space[Any] | None = None,
    for_prediction: bool = False,
    optimizer: bool = True,
    **kwargs: Any,
) -> Any:
    """Load a PPO, A2C or DQN model without unpickling anything from ``path`` (module docstring).

    The file is read once (``read_model_file``: every member bounded); only the entries of
    ``DATA_ENTRIES`` are loaded, each checked (``check_entries``), the serialized ones replaced by
    stand-ins; SB3 gets an in-memory copy of those entries and the file's tensors, so nothing a
    file names is imported or made (no env, no module). The caller's global generators (random,
    numpy, torch) are left as they were.

    ``algo``: the expected algorithm (None: the one the file names). ``observation``/``action``:
    the spaces the model must have (default: the env's, ``pushenv.observation.observation_space()``
    in float32 or float64 and ``Discrete(N_MOTIONS)``); the model keeps its file's dtype unless it
    is loaded onto an ``env`` (then it gets the env's space). ``config``: the run's configuration,
    for the training-only entries of a model that will be trained further. ``for_prediction``:
    see ``stand_ins``; the model also gets no training buffer of the file's size (one
    environment, a one-step rollout buffer or a one-transition replay buffer). ``optimizer``
    False: the policy's optimizer is a ``PredictionOnlyOptimizer`` (a model that only predicts
    never steps it; making a torch optimizer imports ``torch._dynamo``, about a second of a
    process's start). ``kwargs`` go to ``SB3.load`` (``env``, ...).
    """
    require_rl()
    from stable_baselines3 import A2C, DQN, PPO

    if algo is not None and algo not in LOADABLE_ALGOS:
        raise ValueError(f"algo must be one of {list(LOADABLE_ALGOS)}, got {algo!r}")
    model = read_model_file(path)
    data = model.data
    found = detect_algo(path, data)
    if algo is not None and found != algo:
        raise ValueError(f"{path}: a {found.upper()} model, not {algo.upper()}")
    check_entries(path, data, found)
    if observation is None:
        observation = observation_space()
        dtypes: tuple[str, ...] | None = OBSERVATION_DTYPES
    else:
        dtypes = None
    action = spaces.Discrete(N_MOTIONS) if action is None else action
    dtype = check_spaces(path, data, observation, action, dtypes)
    if isinstance(observation, spaces.Box) and dtype != str(observation.dtype) and kwargs.get("env") is None:
        observation = spaces.Box(observation.low.astype(dtype), observation.high.astype(dtype), dtype=np.dtype(dtype))
    check_policy_kwargs(path, data, found)
    objects = custom_objects(path, data, found, observation, action, config, for_prediction)
    if "policy_kwargs" in data and "policy_kwargs" not in objects:
        objects["policy_kwargs"] = stand_ins(data, found, observation, action, config)["policy_kwargs"]()
    if not optimizer and isinstance(objects.get("policy_kwargs"), dict):
        objects["policy_kwargs"] = {
            **objects["policy_kwargs"],
            "optimizer_class": PredictionOnlyOptimizer,
            "optimizer_kwargs": {},
        }
    plain = {key: (None if key in objects or key in DROPPED_ENTRIES else entry) for key, entry in data.items()}
    if for_prediction:
        sizes = {"buffer_size": 1} if found == "dqn" else {"n_steps": 1}
        kwargs = {**sizes, **({} if kwargs.get("env") is not None else {"n_envs": 1}), **kwargs}
    cls: Any = {"ppo": PPO, "a2c": A2C, "dqn": DQN}[found]
    try:
        with _generators_kept():
            return cls.load(_rebuilt_zip(model, plain), device="cpu", custom_objects=objects, **kwargs)
    except Exception as exc:  # torch and key errors from a damaged or foreign file
        raise CorruptFileError(
            f"{path}: cannot load as an SB3 {found.upper()} model ({type(exc).__name__}: {str(exc)[:300]})"
        ) from exc


def load_model(path: str | Path, optimizer: bool = True) -> Any:
    """A PPO, A2C or DQN model file for prediction (the errors of ``load_sb3_model``).

    The model holds no training buffer of the file's size: a DQN gets a one-transition replay
    buffer (the shipped ones name 300 000 transitions, 48 MB), a PPO or A2C a one-step rollout
    buffer, either one environment; prediction uses neither. Schedules that cannot be rebuilt
    get constants (``stand_ins``). ``optimizer`` False: no torch optimizer either
    (``PredictionOnlyOptimizer``; ``load_sb3_model``). The file is read once.
    """
    return load_sb3_model(path, for_prediction=True, optimizer=optimizer)


class PredictionOnlyOptimizer:
    """The optimizer of a model loaded only to predict (``load_sb3_model(..., optimizer=False)``):
    it takes the file's optimizer state and keeps nothing; stepping it is a RuntimeError."""

    def __init__(self, params: Any, **kwargs: Any) -> None:
        del params, kwargs

    def load_state_dict(self, state_dict: Any, strict: bool = True) -> None:
        del state_dict, strict

    def state_dict(self) -> dict[str, Any]:
        return {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.step()

    def step(self, closure: Any = None) -> None:
        raise RuntimeError(
            "this model was loaded for prediction only (no optimizer); load it with "
            "pushenv_agents.loading.load_model(path) to train it"
        )
