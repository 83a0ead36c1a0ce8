"""The docs are true: docstring examples, the README's and the site's code blocks and the tutorial
notebook run; every console command's --help names itself; the site's tools (the docstring pages,
the results pages, the link check) do what they say; licence and citation files parse."""

import doctest
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import pushenv.env

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
sys.path[:0] = [str(DOCS), str(DOCS / "_ext")]  # check_links.py and the Sphinx extension, as modules


def test_env_docstring_examples_run():
    result = doctest.testmod(pushenv.env)
    assert result.attempted > 0 and result.failed == 0


def doc_block(name: str, page: str = "README.md") -> str:
    """The python block after ``<!-- doc-test: name -->`` in ``page`` (a path from the root)."""
    text = (ROOT / page).read_text()
    match = re.search(rf"<!-- doc-test: {re.escape(name)} -->\n```python\n(.*?)\n```", text, re.DOTALL)
    assert match, f"{page} has no python block marked doc-test: {name}"
    return match.group(1)


def readme_block(name: str) -> str:
    """The code block after ``<!-- doc-test: name -->`` in README.md."""
    return doc_block(name)


def shrink(code: str, old: str, new: str) -> str:
    """``code`` with its budget ``old`` replaced by ``new`` (which must occur exactly once)."""
    assert code.count(old) == 1, f"budget {old!r} not found once in the README block"
    return code.replace(old, new)


def test_readme_sb3_block_runs():
    pytest.importorskip("stable_baselines3")
    code = shrink(readme_block("sb3"), "total_timesteps=20_000", "total_timesteps=512")
    namespace: dict = {}
    exec(compile(code, "README.md:sb3", "exec"), namespace)
    assert namespace["model"].num_timesteps == 512
    assert 0 <= int(namespace["action"]) < pushenv.N_MOTIONS and "is_success" in namespace["info"]


def test_readme_cleanrl_block_runs(capsys):
    pytest.importorskip("torch")
    code = shrink(readme_block("cleanrl"), "range(2_000)", "range(450)")
    namespace: dict = {}
    exec(compile(code, "README.md:cleanrl", "exec"), namespace)
    # 450 steps of 8 envs: every first episode has ended by the 400-step limit at the latest.
    assert namespace["episodes"] >= 8 and 0 <= namespace["successes"] <= namespace["episodes"]
    out = capsys.readouterr().out
    assert out.count(" steps\n") == namespace["episodes"]
    assert f"successes in {namespace['episodes']} episodes" in out


def test_licence_is_mit_and_pyproject_says_so():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "Copyright (c) 2026 the pushenv developers" in text
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert not any(c.startswith("License ::") for c in project["classifiers"])  # setuptools refuses both


def test_citation_file_parses_and_matches_the_package():
    text = (ROOT / "CITATION.cff").read_text()
    try:
        import yaml
    except ImportError:  # a plain check of the top-level keys
        keys = {line.split(":", 1)[0] for line in text.splitlines() if line and not line[0].isspace()}
        assert {"cff-version", "title", "version", "authors", "references"} <= keys
        return
    cff = yaml.safe_load(text)
    tomllib = pytest.importorskip("tomllib")
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert str(cff["version"]) == version and cff["license"] == "MIT"
    assert cff["authors"] and all("name" in a or "family-names" in a for a in cff["authors"])
    (paper,) = cff["references"]
    assert paper["title"] == "Planning of Pushing Manipulation by a Mobile Robot Considering Cost of Recovery Motion"
    assert [a["family-names"] for a in paper["authors"]] == ["Saito", "Kobayashi", "Naruse"]
    assert paper["year"] == 2014 and paper["publisher"]["name"] == "SCITEPRESS"


# -- the README's and the site's code blocks -------------------------------------------------------

TESTED_BLOCKS = {"sb3", "cleanrl", "use", "policies", "own-agent"}  # each is run by a test below


def doc_pages() -> list[Path]:
    """README.md, CONTRIBUTING.md and the site's pages."""
    site = sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)
    return [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *site]


def test_every_marked_block_is_run_by_a_test():
    marked = {m for page in doc_pages() for m in re.findall(r"<!-- doc-test: ([\w-]+) -->", page.read_text())}
    assert marked == TESTED_BLOCKS


def test_site_shows_the_readme_blocks_as_they_run():
    """docs/tools.md holds the README's SB3 and CleanRL blocks, docs/usage.md its use block, verbatim."""
    for name in ("sb3", "cleanrl"):
        assert doc_block(name, "docs/tools.md") == readme_block(name)
    use = re.search(r"## Use\n\n```python\n(.*?)\n```", (ROOT / "README.md").read_text(), re.DOTALL)
    assert use and use.group(1) == doc_block("use", "docs/usage.md")


def test_use_block_runs():
    namespace: dict = {}
    exec(compile(doc_block("use", "docs/usage.md"), "docs/usage.md:use", "exec"), namespace)
    assert namespace["frame"].shape == (540, 540, 3) and namespace["info"]["mode"] in pushenv.MODE_NAMES
    assert namespace["info"]["goal"] == (200.0, 200.0)


def test_policies_block_runs(capsys):
    namespace: dict = {}
    exec(compile(doc_block("policies", "docs/usage.md"), "docs/usage.md:policies", "exec"), namespace)
    # repush-best solves every paper episode (docs/results/paper.md): this one too, and says so
    assert capsys.readouterr().out.split()[0] == "True" and namespace["info"]["is_success"]


def test_own_agent_block_runs_as_a_policy_of_the_commands(tmp_path, monkeypatch):
    torch = pytest.importorskip("torch")
    (tmp_path / "my_agents.py").write_text(doc_block("own-agent", "docs/tools.md"))
    net = torch.nn.Sequential(torch.nn.Linear(10, 64), torch.nn.Tanh(), torch.nn.Linear(64, 20))
    torch.save(net.state_dict(), tmp_path / "my_net.pt")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_agents", raising=False)
    policy = pushenv.policies.make("my_agents:make", "paper")
    env = pushenv.PushEnv("paper")
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs, deterministic=True)
    expected = int(net(torch.as_tensor(obs[None, :])).argmax())
    assert action.shape == () and int(action) == expected
    from pushenv.evaluation import get_protocol
    from pushenv.evaluation.runner import run_episodes

    episodes = list(enumerate(get_protocol("random-small").episodes))[:3]
    results = run_episodes(policy, "my_agents:make", "random", episodes)  # the evaluator's lockstep batch
    assert len(results) == 3 and all(r.steps >= 1 for r in results)


def test_readme_is_short_names_the_commands_and_carries_ci_test_command():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    assert "pushenv-compare" in text and text.count("python -m scripts.") == 1  # once, for a checkout
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if "-m pytest" in line]
    assert len(ci) == 1 and re.search(rf"^{re.escape(ci[0])}$", text, re.MULTILINE), ci


# -- console commands -----------------------------------------------------------------------------


def console_scripts() -> dict[str, str]:
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


@pytest.mark.parametrize("name", sorted(console_scripts()))
def test_console_command_help_names_itself(name, capsys):
    module, _, attr = console_scripts()[name].partition(":")
    main = getattr(importlib.import_module(module), attr)
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: {name} "), out[:200]
    assert "python -m scripts" not in out


def test_every_command_the_docs_name_is_a_console_command():
    named = {m for page in doc_pages() for m in re.findall(r"(?<![\w/.-])pushenv-[a-z][a-z-]*[a-z]", page.read_text())}
    assert named and named <= set(console_scripts()), named - set(console_scripts())


def test_checkout_module_still_runs_and_names_the_console_command():
    result = subprocess.run(
        [sys.executable, "-m", "scripts.compare", "--help"], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: pushenv-compare ")


# -- the tutorial notebook ------------------------------------------------------------------------

TUTORIAL = DOCS / "tutorial.ipynb"


def test_tutorial_notebook_runs_on_a_small_budget(tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("stable_baselines3")
    monkeypatch.setenv("PUSHENV_TUTORIAL_BUDGET", "small")  # the kernel inherits the environment
    monkeypatch.setenv("PUSHENV_TUTORIAL_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    notebook = nbformat.read(TUTORIAL, as_version=4)
    for cell in notebook.cells:  # run from scratch: the stored outputs are the full run's
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    resources = {"metadata": {"path": tmp_path}}  # the kernel's working folder
    client = nbclient.NotebookClient(notebook, timeout=600, kernel_name="python3", resources=resources)
    client.execute()  # raises CellExecutionError on the first failing cell
    text = "\n".join(o.get("text", "") for c in notebook.cells if c.cell_type == "code" for o in c.outputs)
    assert "budget: small, 2048 training steps, 20 episodes" in text
    assert re.search(r"repush-best: \d+/20, ", text) and re.search(r"PPO, seed 0: \d+/20, ", text)
    assert "exact McNemar p = " in text
    html = notebook.cells[-2].outputs[-1]["data"]["text/html"]
    assert html.count("data:image/gif;base64,") == 2
    for name in ("repush-best", "ppo"):
        assert (tmp_path / "out" / f"{name}.gif").read_bytes()[:6] == b"GIF89a"
    assert (tmp_path / "out" / "ppo-random" / "best_model.zip").is_file()
    assert list(tmp_path.iterdir()) == [tmp_path / "out"]  # nothing written beside the notebook's folder


def test_tutorial_stores_the_outputs_of_a_full_run():
    """The site renders the stored outputs (it never executes the notebook): they must be the full
    budget's, and every code cell must have run, in order."""
    nbformat = pytest.importorskip("nbformat")
    notebook = nbformat.read(TUTORIAL, as_version=4)
    code = [c for c in notebook.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    assert all(c.outputs for c in code) and not any(o.output_type == "error" for c in code for o in c.outputs)
    assert code[0].outputs[0]["text"].startswith("budget: full, ")


# -- the site's tools -----------------------------------------------------------------------------


def test_env_page_is_the_pushenv_docstring():
    import pushenv_docs

    assert "<!-- docstring: pushenv.env.PushEnv -->" in (DOCS / "env.md").read_text()
    page = pushenv_docs.docstring_markdown("pushenv.env.PushEnv")
    headings = [line for line in page.splitlines() if line.startswith("## ")]
    assert headings[:3] == ["## Description", "## Action Space", "## Observation Space"]
    assert "## Version History" in headings
    fenced = re.findall(r"```pycon\n(.*?)\n```", page, re.DOTALL)
    assert fenced and sum(block.count(">>>") for block in fenced) == page.count(">>>")


def test_docstring_marker_naming_nothing_is_an_error():
    import pushenv_docs

    with pytest.raises(AttributeError):
        pushenv_docs.docstring_markdown("pushenv.env.NoSuchEnv")
    with pytest.raises(ImportError, match="no_such_module"):
        pushenv_docs.docstring_markdown("no_such_module.Thing")


def test_results_page_gets_a_title_and_lifted_headings():
    import pushenv_docs

    source = ["Intro.\n\n### `noisy`: a table\n\n```\n### not a heading\n```\n\n#### detail\n"]
    pushenv_docs.lift_results_page(None, "results/noisy", source)
    assert source[0].splitlines()[0] == "# Protocol `noisy`"
    assert "\n## `noisy`: a table\n" in source[0] and "\n### detail\n" in source[0]
    assert "\n### not a heading\n" in source[0]  # code is left alone
    other = ["### a table\n"]
    pushenv_docs.lift_results_page(None, "results/costs", other)
    assert other == ["# Results: `costs`\n\n## a table\n"]
    titled = ["# A page\n\n## Part\n"]
    pushenv_docs.lift_results_page(None, "results/float32", titled)
    assert titled == ["# A page\n\n## Part\n"]


def test_index_lists_every_page_not_in_its_toctrees():
    import pushenv_docs

    class App:
        class env:  # noqa: N801 (what Sphinx calls it)
            found_docs = {"index", "env", "extra", "results/paper", "api/index"}

    source = ["```{toctree}\n:caption: A\n\nenv\n```\n\n<!-- toctree: unlisted -->\n"]
    pushenv_docs.list_unlisted(App, "index", source)
    assert source[0].endswith("```{toctree}\n:caption: More\n:hidden:\n\nextra\n```\n")
    source = ["```{toctree}\nresults/noisy\n```\n<!-- toctree: unlisted results/ -->\n"]
    pushenv_docs.list_unlisted(App, "results", source)
    assert source[0].endswith("```{toctree}\n:maxdepth: 1\n\nresults/paper\n```\n")  # visible, in its page
    App.env.found_docs = {"index", "env"}
    source = ["```{toctree}\nenv\n```\n<!-- toctree: unlisted -->"]
    pushenv_docs.list_unlisted(App, "index", source)
    assert "More" not in source[0] and "unlisted" not in source[0]


def test_link_check_finds_missing_files_anchors_and_images(tmp_path):
    import check_links

    (tmp_path / "sub").mkdir()
    (tmp_path / "index.html").write_text(
        '<a href="sub/a.html#there">ok</a> <a href="sub/a.html#gone">bad anchor</a> <a href="b.html">missing</a>'
        '<img src="fig.png"> <a href="https://example.org/x.html">external</a> <a href="#top" id="top">self</a>'
        '<a href="sub/">folder</a> <a href="../outside.html">outside</a>'
    )
    (tmp_path / "sub" / "a.html").write_text('<h2 id="there">x</h2>')
    (tmp_path / "sub" / "index.html").write_text('<img srcset="../fig.png 1x, ../index.html 2x">')
    problems = check_links.broken_links(tmp_path)
    assert len(problems) == 5, problems
    assert [p.split(":")[0] for p in problems] == ["index.html"] * 4 + ["sub/index.html"]
    assert any("no id 'gone'" in p for p in problems) and any("no such file b.html" in p for p in problems)
    assert any("outside the site" in p for p in problems)
    assert sum("fig.png" in p for p in problems) == 2
    assert check_links.main([str(tmp_path)]) == 1
    (tmp_path / "fig.png").write_bytes(b"")
    (tmp_path / "b.html").write_text("")
    assert len(check_links.broken_links(tmp_path)) == 2


def test_link_check_refuses_a_folder_without_a_site(tmp_path, capsys):
    import check_links

    assert check_links.main([str(tmp_path)]) == 2
    assert "holds no index.html" in capsys.readouterr().err
