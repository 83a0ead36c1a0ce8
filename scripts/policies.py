"""The commands' view of ``pushenv.policies``: checking a list of policies, the default list, and
an agent's training seeds as the runs of a comparison.

Every policy a command takes is an id of ``pushenv.policies`` (``repush-best``, ``ppo``, ``ppo@3``),
a model file (``runs/my_ppo.zip``) or ``module:attr`` (a factory of one's own), with keyword
arguments as ``id:key=value,...`` (``pushenv.evaluation.policies.parse_policy``). One lookup,
``pushenv.policies.spec``, checks a name and builds it; this module only composes it for lists.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pushenv import policies
from pushenv.evaluation.policies import Policy, PolicyRequest, RegistryBuilder
from pushenv.evaluation.runner import get_policy
from pushenv.scenarios import NoiseConfig
from pushenv_agents.registration import RL_EXTRA, installed

__all__ = [
    "RL_EXTRA",
    "agents_installed",
    "build_policy",
    "build_unlisted",
    "check_not_a_policy_file",
    "model_file_of",
    "check_policy_names",
    "default_policies",
    "expand_agents",
    "refuse_repeats",
    "runs_per_seed",
]


def agents_installed() -> bool:
    """Whether the agents' learning libraries (stable-baselines3, torch) are installed."""
    return installed()


def runs_per_seed(name: str) -> bool:
    """Whether a comparison runs ``name`` once per training seed (``ppo``) or is one seed (``ppo@3``)."""
    try:
        spec = policies.spec(name)
    except ValueError:
        return False
    return spec.variants is not None or spec.family == "<agent>@<seed>"


def check_policy_names(names: Sequence[str], scenarios: Sequence[str] = (), models_dir: Path | None = None) -> None:
    """ValueError naming every policy that cannot run on one of ``scenarios`` (an unknown id, a
    malformed family member, a missing model or file), before any work."""
    checked = (policies.check(name, scenario, models_dir) for name in names for scenario in scenarios or ("paper",))
    problems = [why for why in checked if why is not None]
    if problems:
        raise ValueError("bad policy name(s): " + "; ".join(dict.fromkeys(problems)))


def default_policies(scenarios: Sequence[str], models_dir: Path | None = None) -> tuple[list[PolicyRequest], list[str]]:
    """Every listed id that runs on some of ``scenarios`` (the agents' after the others'), and a
    note per id left out (an agent without its learning libraries or without a model for any)."""
    chosen: list[PolicyRequest] = []
    skipped: dict[str, list[str]] = {}
    for name in sorted(policies.ids(), key=runs_per_seed):  # stable: registration order otherwise
        reasons = [policies.check(name, scenario, models_dir) for scenario in scenarios]
        if any(why is None for why in reasons):
            chosen.append(PolicyRequest(name))
        else:
            why = str(reasons[0]).removeprefix(f"{name!r}: ")
            skipped.setdefault(why, []).append(name)
    return chosen, [f"{', '.join(names)} skipped: {why}" for why, names in skipped.items()]


def expand_agents(
    requests: Sequence[PolicyRequest], scenario: str, models_dir: Path | None = None
) -> tuple[list[PolicyRequest], list[str]]:
    """``requests`` with each id that runs per training seed (``ppo``) replaced by one request per
    seed with a model for ``scenario`` (``ppo@0``, ``ppo@1``, ...), and the ids so expanded."""
    out: list[PolicyRequest] = []
    expanded: list[str] = []
    for request in requests:
        seeds = policies.variants(request.name, scenario, models_dir)
        if seeds is None:
            out.append(request)
        else:
            out += [PolicyRequest(seed, request.kwargs) for seed in seeds]
            expanded.append(request.name)
    return out, expanded


def build_unlisted(
    requests: Sequence[PolicyRequest], scenarios: Sequence[str], build: RegistryBuilder, models_dir: Path | None = None
) -> None:
    """Build now, on each of ``scenarios``, every request that is not a listed id as given (a model
    file, a factory, keywords), so that a bad one is refused (ValueError) before any output is
    written; a listed agent's seeds (``ppo`` -> ``ppo@0`` ..) are only checked (their model files
    exist) and loaded in the workers that run them. Also refuses a list whose labels repeat once
    the agents' seeds are listed."""
    listed = set(policies.ids())
    for scenario in scenarios:
        expanded, _ = expand_agents(requests, scenario, models_dir)
        refuse_repeats([r.label for r in expanded], f" once the agents' seeds are listed ({scenario})")
        for request in requests:
            if not request.kwargs and request.name in listed:
                continue
            for member in expand_agents([request], scenario, models_dir)[0]:
                if policies.check(member.name, scenario, models_dir) is None:
                    get_policy(member, scenario, build=build)


def check_not_a_policy_file(
    output: Path | None, flag: str, requests: Sequence[PolicyRequest], scenario: str, models_dir: Path | None = None
) -> None:
    """ValueError if the file a command would write (``flag``) is the model file of one of
    ``requests`` (expanded: ``ppo@3``, ``my_ppo.zip``) on ``scenario``: the results would replace
    the model they were measured on (``--json my_ppo.zip``)."""
    if output is None:
        return
    target = Path(output).resolve()
    for request in requests:
        path = model_file_of(request.name, scenario, models_dir)
        if path is not None and path.resolve() == target:
            raise ValueError(f"{flag} {str(output)!r} is the model file of policy {request.name!r}; write elsewhere")


def model_file_of(name: str, scenario: str, models_dir: Path | None = None) -> Path | None:
    """The model file policy ``name`` loads on ``scenario`` (a ``.zip`` given, or an agent's seed
    ``ppo@3`` in the model folders), or None for a policy of no file (a planner, a factory)."""
    if name.endswith(".zip"):
        return Path(name)
    try:
        spec = policies.spec(name)
    except ValueError:
        return None
    if spec.family != "<agent>@<seed>":
        return None
    from pushenv_agents.paths import model_path

    return model_path(str(spec.kwargs["agent"]), scenario, int(spec.kwargs["seed"]), models_dir)


def file_stem(label: str) -> str:
    """A policy's label as it appears in file names (figures): letters, digits, '-' and '_'."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def refuse_repeats(labels: list[str], when: str = "") -> None:
    """ValueError naming the policies that ``labels`` lists more than once (``when``: where; a model
    file counts by its resolved path), or whose labels would share a file name (``file_stem``:
    ``a/m.zip`` and ``a_m.zip``)."""
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    files: dict[str, list[str]] = {}
    for label in labels:  # one model file spelled two ways (runs/m.zip, ./runs/m.zip) is one policy
        if label.endswith(".zip"):
            files.setdefault(str(Path(label).resolve()), []).append(label)
    repeated += [sorted(found)[0] for found in files.values() if len(set(found)) > 1]
    if repeated:
        raise ValueError(f"policy list repeats a policy{when}: {repeated} in {labels}; give each policy once")
    stems: dict[str, list[str]] = {}
    for label in labels:
        stems.setdefault(file_stem(label), []).append(label)
    clashes = [found for found in stems.values() if len(found) > 1]
    if clashes:
        raise ValueError(
            f"policies {clashes[0]}{when} would share the figure file name {file_stem(clashes[0][0])!r}; "
            "rename one (a model file's label is its path)"
        )


def build_policy(
    request: PolicyRequest,
    scenario: str,
    noise: NoiseConfig | None = None,
    progress: bool = True,
    models_dir: str | Path | None = None,
) -> Policy:
    """The policy of ``request`` on ``scenario`` (``RegistryBuilder``: the world's ``noise`` for the
    policies that model it, the planners' build bars, the agents' model folder)."""
    builder = RegistryBuilder(progress, None if models_dir is None else Path(models_dir))
    policy: Any = builder(request, scenario, noise)
    return policy
