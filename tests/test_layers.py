"""The layers import one way, read from the source (ast), so that strings handed to
``importlib.import_module`` or ``__import__`` count as imports too.

    pushenv   <-  planners, agents  <-  scripts (the comparison, the sweeps, the CLIs)

The folders install as ``pushenv``, ``pushenv_planners``, ``pushenv_agents`` and
``pushenv_scripts`` (``IMPORT_NAME``). ``pushenv`` imports nothing of the others; the planners and
the agents import ``pushenv`` and neither each other nor the scripts. No package loads our own
modules by name at run time.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parent.parent
OURS = ("pushenv", "planners", "agents", "scripts")  # the folders
IMPORT_NAME = {
    "pushenv": "pushenv",
    "planners": "pushenv_planners",
    "agents": "pushenv_agents",
    "scripts": "pushenv_scripts",
}
FOLDER_NAMES = ("planners", "agents", "scripts")  # not importable once installed: never imported by these names
OUR_NAMES = (*IMPORT_NAME.values(), *FOLDER_NAMES)
FORBIDDEN = {
    "pushenv": {"pushenv_planners", "pushenv_agents", "pushenv_scripts", *FOLDER_NAMES},
    "planners": {"pushenv_agents", "pushenv_scripts", *FOLDER_NAMES},
    "agents": {"pushenv_planners", "pushenv_scripts", *FOLDER_NAMES},
    "scripts": set(FOLDER_NAMES),
}


def _module_name(path: Path) -> str:
    """The installed module name of a source file (``planners/grid.py`` -> ``pushenv_planners.grid``)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    parts[0] = IMPORT_NAME[parts[0]]
    return ".".join(parts)


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute module of ``from <level dots><name> import ...`` inside ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def imports_of(path: Path) -> list[tuple[int, str, str]]:
    """(line, imported module, how) for every import of ``path``, static or by name."""
    module = _module_name(path)
    is_package = path.name == "__init__.py"
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name, "import") for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, is_package, node.level, node.module)
            found.append((node.lineno, target, "from-import"))
            # ``from scripts import compare`` names a module too
            found += [(node.lineno, f"{target}.{alias.name}", "from-import") for alias in node.names]
        elif isinstance(node, ast.Call):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
            if called in ("import_module", "__import__") and node.args:
                arg = node.args[0]
                if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                    found.append((node.lineno, arg.value, f"{called}(string)"))
                else:
                    found.append((node.lineno, "<computed>", f"{called}(computed name)"))
    return found


def _sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("package", OURS)
def test_imports_flow_one_way(package: str) -> None:
    bad = []
    for path in _sources(package):
        for line, target, how in imports_of(path):
            top = target.split(".")[0]
            if top in FORBIDDEN[package]:
                bad.append(f"{path.relative_to(ROOT)}:{line} {how} {target}")
    assert not bad, f"{package} must not import {sorted(FORBIDDEN[package])}:\n" + "\n".join(bad)


REGISTRY = ROOT / "pushenv" / "policies.py"  # the one module that imports by name: entry points


@pytest.mark.parametrize("package", OURS)
def test_no_import_by_name_of_our_modules(package: str) -> None:
    """Loading by name hides the dependency graph: every import of our code is a static one, but
    the policy registry's entry points, whose strings are checked below."""
    bad = []
    for path in _sources(package):
        for line, target, how in imports_of(path):
            if "(" in how and (target == "<computed>" or target.split(".")[0] in OUR_NAMES):
                if path == REGISTRY and target == "<computed>" and how.startswith("import_module"):
                    continue
                bad.append(f"{path.relative_to(ROOT)}:{line} {how} {target}")
    assert not bad, "imports by name at run time:\n" + "\n".join(bad)


def _entry_point_strings(path: Path) -> list[tuple[int, str]]:
    """Every string constant of ``path`` that looks like ``module:attr`` with a module of ours."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            module, sep, attr = node.value.partition(":")
            if sep and attr and module.split(".")[0] in OUR_NAMES and " " not in node.value:
                found.append((node.lineno, module))
    return found


@pytest.mark.parametrize("package", OURS)
def test_registered_entry_points_keep_the_layers(package: str) -> None:
    """A registration's ``"module:attr"`` is an import done later by the registry: it must point
    where the registering layer may import (the planners register planners' code, the agents the
    agents', the bottom layer its own)."""
    bad = []
    for path in _sources(package):
        for line, module in _entry_point_strings(path):
            top = module.split(".")[0]
            if top in FORBIDDEN[package] or top in FOLDER_NAMES:
                bad.append(f"{path.relative_to(ROOT)}:{line} entry point into {module}")
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["pushenv.policies"]
    for name, value in config.items():
        module = value.partition(":")[0]
        folder = {v: k for k, v in IMPORT_NAME.items()}.get(module.split(".")[0])
        if folder not in ("planners", "agents") or not (ROOT / folder / (module.split(".", 1)[1] + ".py")).is_file():
            bad.append(f"pyproject entry point {name} = {value}: not a module of the planners or the agents")
    assert not bad, "\n".join(bad)


def test_the_checker_sees_every_kind_of_import(tmp_path: Path) -> None:
    """The ast reader itself: static, relative and by-name imports are all found."""
    probe = ROOT / "pushenv" / "_layers_probe.py"
    source = (
        "import planners.grid\n"
        "from agents import load_agent\n"
        "from .evaluation import runner\n"
        "import importlib\n"
        "importlib.import_module('scripts.compare')\n"
        "__import__(name)\n"
    )
    probe.write_text(source)
    try:
        found = {(target, how) for _, target, how in imports_of(probe)}
    finally:
        probe.unlink()
    assert ("planners.grid", "import") in found
    assert ("agents", "from-import") in found
    assert ("pushenv.evaluation.runner", "from-import") in found
    assert ("scripts.compare", "import_module(string)") in found
    assert ("<computed>", "__import__(computed name)") in found


def test_env_alone_imports_no_plotting_or_learning_library() -> None:
    """``gym.make`` and an episode's steps load neither matplotlib nor torch nor SB3."""
    code = (
        "import sys, gymnasium as gym, pushenv\n"
        "env = gym.make('pushenv/Push-v0', scenario='random', render_mode='rgb_array')\n"
        "env.reset(seed=0); env.step(6); env.render()\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('matplotlib', 'torch', 'stable_baselines3'))\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == "", f"the env imported {out.stdout.strip()}"


def test_no_generic_top_level_module_is_installed() -> None:
    """``planners/``, ``agents/`` and ``scripts/`` are a checkout's folders: installed, each goes by
    a name of the project's (a user's own ``agents/`` cannot shadow it), and every package of the
    tree is installed (a package list that forgot one would break the wheel)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    installed = set(config["packages"])
    assert all(p.split(".")[0].startswith("pushenv") for p in installed), installed
    assert config["package-dir"] == {IMPORT_NAME[f]: f for f in FOLDER_NAMES}
    in_tree = {_module_name(init) for package in OURS for init in (ROOT / package).rglob("__init__.py")}
    assert installed == in_tree
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert all(target.startswith("pushenv_scripts.") for target in scripts.values()), scripts
