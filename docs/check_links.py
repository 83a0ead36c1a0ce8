"""Check every local link, anchor and image of a built site: ``python docs/check_links.py docs/_build/html``.

Each ``href`` and ``src`` of every HTML page that names no scheme (``http:``, ``mailto:``, ``data:``)
must point at a file of the site (a folder: its ``index.html``), and a ``#fragment`` at an ``id`` of
the page it names. Prints one line per broken link and exits 1 if there is any (0 otherwise).
"""

from __future__ import annotations

import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

# Sphinx's own search page and generated indexes link into themselves with script-filled targets.
SKIPPED_PAGES = {"search.html", "genindex.html", "py-modindex.html"}


class _Page(HTMLParser):
    """The ids of one page and its local references (attribute, target)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.ids: set[str] = set()
        self.refs: list[tuple[str, str]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if value is None:
                continue
            if name in ("id", "name"):
                self.ids.add(value)
            elif name in ("href", "src"):
                self.refs.append((name, value))
            elif name == "srcset":
                self.refs.extend(("srcset", part.split()[0]) for part in value.split(",") if part.strip())


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8", errors="replace"))
    return page


def broken_links(site: Path) -> list[str]:
    """One line per broken local link, image or anchor of the HTML pages under ``site``."""
    site = site.resolve()
    if not (site / "index.html").is_file():
        raise FileNotFoundError(f"{site} holds no index.html: build the site first")
    pages = {path: _parse(path) for path in sorted(site.rglob("*.html"))}
    problems = []
    for path, page in pages.items():
        if path.name in SKIPPED_PAGES and path.parent == site:
            continue
        for attr, ref in page.refs:
            parts = urlsplit(ref)
            if parts.scheme or parts.netloc or ref.startswith("//"):
                continue  # external: not this check's business
            target = path if not parts.path else (path.parent / unquote(parts.path)).resolve()
            if target.is_dir():
                target = target / "index.html"
            where = f"{path.relative_to(site)}: {attr}={ref!r}"
            if not target.is_relative_to(site):
                problems.append(f"{where} points outside the site")
            elif not target.is_file():
                problems.append(f"{where}: no such file {target.relative_to(site)}")
            elif parts.fragment and target.suffix == ".html":
                ids = pages[target].ids if target in pages else _parse(target).ids
                if unquote(parts.fragment) not in ids:
                    problems.append(f"{where}: no id {parts.fragment!r} in {target.relative_to(site)}")
    return problems


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python docs/check_links.py SITE_DIR", file=sys.stderr)
        return 2
    try:
        problems = broken_links(Path(args[0]))
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for line in problems:
        print(line)
    n_pages = sum(1 for _ in Path(args[0]).rglob("*.html"))
    print(f"{len(problems)} broken local links in {n_pages} pages", file=sys.stderr if problems else sys.stdout)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
