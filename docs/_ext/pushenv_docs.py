"""What the pushenv site adds to Sphinx: pages built from docstrings, and the generated results pages.

- ``<!-- docstring: module.Name -->`` on a line of its own is replaced, when the page is read, by
  that object's docstring as Markdown (the env page is ``PushEnv``'s docstring, Gymnasium-style:
  ``## Description``, ``## Action Space``, ...), with its doctest lines in a ``pycon`` block.
- The tables under ``results/`` are written by the commands (``pushenv-compare``, ...) and start
  at ``###``, or with a paragraph: each without a title of its own gets one from its file name
  (a protocol's: "Protocol `noisy`") and its headings lifted to start at ``##``, in the text
  Sphinx reads (the files stay as the commands wrote them).
- ``<!-- toctree: unlisted -->`` in the index becomes a toctree "More" of the top-level pages
  that no toctree of the index names, so that a new page is in the navigation (and the build,
  whose warnings are errors, does not fail on a page in no toctree) before it gets its place;
  ``<!-- toctree: unlisted results/ -->`` lists the pages of ``results/`` that the page's own
  toctrees do not name (a table a command wrote there since).
- API pages: ``PushEnv``'s class docstring is Markdown, not reStructuredText, so autodoc shows its
  summary line and a link to the env page instead of the Markdown.
"""

from __future__ import annotations

import importlib
import inspect
import re
from typing import Any

MARKER = re.compile(r"^<!-- docstring: ([\w.]+) -->$", re.MULTILINE)
UNLISTED = re.compile(r"^<!-- toctree: unlisted(?: ([\w-]+/))? -->$", re.MULTILINE)
TOCTREE = re.compile(r"^```\{toctree\}\n(.*?)^```", re.MULTILINE | re.DOTALL)
HEADING = re.compile(r"^(#{1,6}) ")
FENCE = re.compile(r"^(```|~~~)")
MARKDOWN_DOCSTRINGS = {"pushenv.env.PushEnv", "pushenv.PushEnv"}
RESULTS_TITLES = {
    "noise_sweep": "Success against noise",
    "sweep": "The training sweep of the shipped models",
    "thresholds": "Fixed thresholds against eq. 9, best settings",
    "thresholds-paper": "Fixed thresholds against eq. 9, the paper's discretization",
    "thresholds-2000": "Fixed thresholds against eq. 9, 2,000 episodes per noise level",
}


def protocol_names() -> set[str]:
    """The evaluator's protocol names (a results table named after one is that protocol's)."""
    from pushenv.evaluation.protocols import protocol_names as names

    return set(names())


def resolve(dotted: str) -> Any:
    """The object named ``module.attr[.attr...]``; ImportError naming it otherwise."""
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(f"docstring marker names {dotted!r}, which does not import")


def docstring_markdown(dotted: str) -> str:
    """The docstring of ``dotted`` as a page body: its summary line as a paragraph, its doctest
    examples (``>>>`` and their output) fenced as ``pycon`` so that Markdown shows them as code."""
    doc = inspect.getdoc(resolve(dotted))
    if not doc:
        raise ValueError(f"{dotted} has no docstring to build a page from")
    out: list[str] = []
    in_doctest = False
    for line in doc.splitlines():
        if line.startswith(">>>") and not in_doctest:
            out.append("```pycon")
            in_doctest = True
        elif in_doctest and not line.strip():
            out.append("```")
            in_doctest = False
        out.append(line)
    if in_doctest:
        out.append("```")
    return "\n".join(out)


def fill_docstrings(app: Any, docname: str, source: list[str]) -> None:
    source[0] = MARKER.sub(lambda m: docstring_markdown(m.group(1)), source[0])


def list_unlisted(app: Any, docname: str, source: list[str]) -> None:
    match = UNLISTED.search(source[0])
    if not match:
        return
    prefix = match.group(1) or ""
    listed: set[str] = set()
    for body in TOCTREE.findall(source[0]):
        listed.update(line.strip() for line in body.splitlines() if line.strip() and not line.startswith(":"))
    unlisted = sorted(
        name
        for name in app.env.found_docs
        if name.startswith(prefix) and "/" not in name[len(prefix) :] and name != docname and name not in listed
    )
    options = ":maxdepth: 1\n" if prefix else ":caption: More\n:hidden:\n"
    toctree = "```{toctree}\n" + options + "\n" + "\n".join(unlisted) + "\n```" if unlisted else ""
    source[0] = source[0][: match.start()] + toctree + source[0][match.end() :]


def heading_levels(text: str) -> list[int]:
    """The levels of the Markdown headings of ``text``, outside fenced code."""
    levels, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and (m := HEADING.match(line)):
            levels.append(len(m.group(1)))
    return levels


def lift_results_page(app: Any, docname: str, source: list[str]) -> None:
    """A results table without a single top heading gets a title, its headings start at ``##``."""
    if not docname.startswith("results/"):
        return
    text = source[0]
    levels = heading_levels(text)
    if levels and levels[0] == 1 and levels.count(1) == 1:
        return  # a page with its own title (float32.md)
    shift = (min(levels) - 2) if levels else 0
    lines, fenced = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and shift > 0 and HEADING.match(line):
            line = line[shift:]
        lines.append(line)
    stem = docname.split("/", 1)[1]
    title = RESULTS_TITLES.get(stem) or (f"Protocol `{stem}`" if stem in protocol_names() else f"Results: `{stem}`")
    source[0] = f"# {title}\n\n" + "\n".join(lines) + "\n"


def short_markdown_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    if what == "class" and name in MARKDOWN_DOCSTRINGS and lines:
        summary = lines[0]
        lines[:] = [summary, "", "Spaces, rewards, modes, ids and their keywords, versions: :doc:`/env`."]


def setup(app: Any) -> dict[str, Any]:
    app.connect("source-read", fill_docstrings)
    app.connect("source-read", list_unlisted)
    app.connect(
        "env-get-outdated", lambda app, env, added, changed, removed: ["index", "results"] if added or removed else []
    )
    app.connect("source-read", lift_results_page)
    app.connect("autodoc-process-docstring", short_markdown_docstring)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
