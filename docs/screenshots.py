"""Screenshots of the built site in headless Chromium: ``python docs/screenshots.py [--site DIR] [--out DIR]``.

Serves the built site (``sphinx-build -b html docs docs/_build/html`` first) on 127.0.0.1 at a free
port, for as long as the screenshots take, and has Debian's ``chromium`` (``apt-get install
chromium``) take whole-page PNGs of the index, the env page, the tutorial, the results and an API
page, at a laptop's width and a phone's, cut into tiles of 1600 px (empty ones left out), into
``docs/_build/screenshots/``: to look at what a reader sees (tables too wide, figures missing, code
unreadable). Nothing here runs in the tests.
"""

from __future__ import annotations

import argparse
import functools
import http.server
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

HERE = Path(__file__).resolve().parent
PAGES = {"index": "index.html", "env": "env.html", "tutorial": "tutorial.html", "results": "results.html",
         "api": "api/pushenv.html"}
SIZES = {"desktop": (1280, 12000), "phone": (390, 12000)}  # width x height [px]: taller than any page
TILE = 1600  # [px] height of each PNG the page is cut into, so that each can be read at full size
CHROMIUM_FLAGS = [  # no sandbox as root; no network but loopback here: no background requests
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
    "--virtual-time-budget=5000",  # [ms] of page time to load fonts, images and scripts before the shot
]


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 (the base class's name)
        pass


def chromium() -> str:
    """The Chromium executable; SystemExit naming the package otherwise."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if path := shutil.which(name):
            return path
    raise SystemExit("error: no chromium on PATH (Debian: apt-get install -y chromium)")


def screenshot(browser: str, url: str, out: Path, size: tuple[int, int]) -> None:
    """One PNG of ``url`` at ``size``, by a fresh Chromium profile (removed afterwards)."""
    with tempfile.TemporaryDirectory(prefix="pushenv-chromium-") as profile:
        cmd = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
               f"--screenshot={out}", url]  # fmt: skip
        result = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if result.returncode != 0 or not out.is_file():
        raise SystemExit(f"error: chromium failed on {url} (exit {result.returncode}): {result.stderr[-2000:]}")


def tiles(shot: Path, stem: str) -> list[Path]:
    """Cut ``shot`` into ``stem``-1.png, -2.png, ... of ``TILE`` px each, leaving out the tiles in
    which every row is the same (the empty window below a short page); remove ``shot``."""
    from PIL import Image, ImageChops

    with Image.open(shot) as image:
        page = image.convert("RGB")
    out: list[Path] = []
    for top in range(0, page.height, TILE):
        tile = page.crop((0, top, page.width, min(top + TILE, page.height)))
        first_row = tile.crop((0, 0, tile.width, 1)).resize(tile.size)
        if ImageChops.difference(tile, first_row).getbbox() is None:
            continue
        path = shot.with_name(f"{stem}-{len(out) + 1}.png")
        tile.save(path)
        out.append(path)
    shot.unlink()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python docs/screenshots.py", description=__doc__.splitlines()[0])
    parser.add_argument("--site", type=Path, default=HERE / "_build" / "html", help="the built site")
    parser.add_argument("--out", type=Path, default=HERE / "_build" / "screenshots", help="where the PNGs go")
    parser.add_argument("--pages", nargs="+", choices=sorted(PAGES), default=sorted(PAGES), help="pages to take")
    args = parser.parse_args(argv)
    if not (args.site / "index.html").is_file():
        parser.error(f"--site {args.site} holds no index.html: build the site first")
    browser = chromium()
    args.out.mkdir(parents=True, exist_ok=True)
    handler = functools.partial(_QuietHandler, directory=str(args.site))
    with http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler) as server:
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        try:
            port = server.server_address[1]
            for name in args.pages:
                for kind, size in SIZES.items():
                    for old in args.out.glob(f"{name}-{kind}-*.png"):
                        old.unlink()
                    shot = args.out / f"{name}-{kind}.png"
                    screenshot(browser, f"http://127.0.0.1:{port}/{PAGES[name]}", shot, size)
                    for path in tiles(shot, f"{name}-{kind}"):
                        print(f"wrote {path}")
        finally:
            server.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
