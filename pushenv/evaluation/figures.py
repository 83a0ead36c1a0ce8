"""The comparison's figures (matplotlib, Agg backend, PNG written atomically beside the results).

- ``success_figure``: success rate with its 95 % Wilson interval for every policy (an agent
  run with several training seeds: the seeds' mean with its bootstrap interval, and a dot per seed);
- ``trajectory_figure``: one episode split into its phases, robot and object drawn at every
  step, coloured by mode as in the paper's Fig. 10 (robot blue when pushing, green when
  approaching, teal and dashed when re-approaching; object red);
- ``particles_figure``: the particle spread of the object while pushing after an approach
  (paper Fig. 8);
- ``value_map_figure``: the re-push value V(r, phi) and its threshold policy (paper Fig. 9);
- ``noise_sweep_figure``: success rate against the world's noise, one line per policy, over
  protocols that share their starts (``noisy``, ``noisy-2x`` .. ``noisy-4x``);
- ``threshold_sweep_figure``: success and mean cost of fixed re-push thresholds phi_a against
  phi_a, one line per protocol, the value-based rule as a level line (``scripts.threshold_sweep``).

Figures are drawn again only when what they show changes: ``memo_png`` keeps each PNG in the
pushenv cache (``pushenv.cache``) under the digest of the figure's data and title, keyed also by
the drawing code (the source of this module and of any module named by the caller), matplotlib's
version and its rcParams, so a rerun of the comparison with the same data does not redraw, and
any change of the data, the code or the style does.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import io
import os
import re
import textwrap
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, ParamSpec

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.patches import Circle, Patch, Rectangle  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from pushenv.cache import cached_arrays, content_digest  # noqa: E402
from pushenv.evaluation.report import noise_sweep, rate_interval, row_label, table_rows  # noqa: E402
from pushenv.evaluation.runner import EpisodeResult  # noqa: E402
from pushenv.evaluation.seeds import split_seed_label  # noqa: E402
from pushenv.io import atomic_path, atomic_write_bytes  # noqa: E402
from pushenv.physics import PhysicsParams  # noqa: E402

__all__ = [
    "success_figure",
    "trajectory_figure",
    "trajectory_png",
    "trajectory_key",
    "draw_trajectory",
    "phases",
    "particles_figure",
    "value_map_figure",
    "noise_sweep_figure",
    "threshold_sweep_figure",
    "memo_png",
]

DPI = 110
P = ParamSpec("P")
MODE_COLOURS = {"approach": "tab:green", "push": "tab:blue", "repush": "tab:cyan"}
MODE_LINES = {"approach": "-", "push": "-", "repush": "--"}  # re-push dashed: told from push in grey print too
OBJECT_COLOUR = "tab:red"


def _save(fig: Any, path: Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _png(fig: Any) -> bytes:
    """The figure as PNG bytes, at its own size (its layout fixed by the caller: no second
    drawing pass for a tight bounding box)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=DPI, format="png")
    plt.close(fig)
    return buffer.getvalue()


@functools.cache
def _source_digest(files: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for name in (__file__, *files):
        h.update(Path(name).read_bytes())
    return h.hexdigest()


def memo_png(kind: str, inputs: Any, draw: Callable[[], bytes], code: Sequence[str | Path] = ()) -> bytes:
    """The PNG ``draw()`` makes, from the pushenv cache when the same ``inputs`` (anything
    ``pushenv.cache.content_digest`` takes: the figure's data, title, sizes) were drawn before by
    the same code: this module and the source files ``code``, matplotlib's version and rcParams.
    Kept in ``$PUSHENV_FIGURE_CACHE`` if set, else in the pushenv cache folder."""
    style = content_digest([(key, repr(value)) for key, value in sorted(matplotlib.rcParams.items())])
    source = _source_digest(tuple(map(str, code)))
    version = f"figures matplotlib-{matplotlib.__version__} dpi-{DPI} rc-{style} src-{source}"
    arrays, _ = cached_arrays(
        f"figure-{kind}",
        {"kind": kind, "inputs": content_digest(inputs)},
        lambda: {"png": np.frombuffer(draw(), dtype=np.uint8)},
        os.environ.get("PUSHENV_FIGURE_CACHE") or None,  # else the pushenv cache folder
        required=("png",),
        version=version,
    )
    return arrays["png"].tobytes()


def _memo_file(kind: str) -> Callable[[Callable[P, Path]], Callable[P, Path]]:
    """Decorate a ``figure(..., path, ...) -> path`` function with ``memo_png``: every argument
    but ``path`` is the figure's input (``params=None`` as the default ``PhysicsParams()`` it
    draws); a hit writes the stored PNG to ``path`` atomically."""

    def decorate(figure: Callable[P, Path]) -> Callable[P, Path]:
        signature = inspect.signature(figure)

        @functools.wraps(figure)
        def memoized(*args: P.args, **kwargs: P.kwargs) -> Path:
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            path = Path(bound.arguments.pop("path"))
            if "params" in bound.arguments and bound.arguments["params"] is None:
                bound.arguments["params"] = PhysicsParams()
            drawn = []

            def draw() -> bytes:
                drawn.append(figure(*args, **kwargs))
                return path.read_bytes()

            png = memo_png(kind, dict(bound.arguments), draw)
            if not drawn:
                atomic_write_bytes(path, png)
            return path

        return memoized

    return decorate


LOW_BAR = 8.0  # [%]: a bar this low has its count written above it, not inside
BAR_FAMILIES = {  # the success bars' colour: which kind of policy (``policy_kind``)
    "planners, best settings": "tab:blue",
    "the paper's planners": "tab:orange",
    "approach in the object's frame": "tab:gray",
    "agents": "tab:green",
    "others": "tab:purple",
}


_PLANNER = re.compile(r"(?P<rule>repush|push-only|fixed-\d+(?:\.\d+)?)(?P<variant>-best|-object-frame)?")
AGENT, BEST, PAPER, OBJECT_FRAME, OTHER = "agent", "-best", "", "-object-frame", "other"


def policy_kind(label: str, aggregate: bool = False) -> tuple[str, str | None]:
    """(kind, re-push rule) of a policy by its label, for the figures' colours and line styles:
    ``AGENT`` for an agent's seeds (``aggregate``), one seed (``ppo@3``) or an SB3 model file;
    the planners of a re-push rule (``repush``, ``push-only``, ``fixed-<deg>``, their keyword
    arguments dropped) ``BEST``, ``PAPER`` or ``OBJECT_FRAME`` by their suffix; else ``OTHER``."""
    name = label.split("(")[0].strip()
    if aggregate or split_seed_label(name) is not None or name.endswith(".zip"):
        return AGENT, None
    match = _PLANNER.fullmatch(name)
    if match is None:
        return OTHER, None
    return match["variant"] or PAPER, match["rule"]


BAR_FAMILY_NAMES = {BEST: "planners, best settings", PAPER: "the paper's planners",
                    OBJECT_FRAME: "approach in the object's frame", AGENT: "agents", OTHER: "others"}  # fmt: skip


def _bar_family(row: Mapping[str, Any]) -> str:
    """Which ``BAR_FAMILIES`` a success bar's policy belongs to (``policy_kind``)."""
    kind, _ = policy_kind(str(row.get("policy", row_label(row))), aggregate="runs" in row)
    return BAR_FAMILY_NAMES[kind]


BAR_GROUP_GAP = 0.6  # [bar widths] between two families of bars


def bar_positions(families: Sequence[str]) -> tuple[list[int], np.ndarray]:
    """The order of the bars, grouped by family in ``BAR_FAMILIES``' order (the table's order
    within a family), and the x position of each bar in that order, a gap between families."""
    rank = {family: i for i, family in enumerate(BAR_FAMILIES)}
    order = sorted(range(len(families)), key=lambda i: (rank[families[i]], i))
    x, position = [], 0.0
    for n, i in enumerate(order):
        if n and families[i] != families[order[n - 1]]:
            position += BAR_GROUP_GAP
        x.append(position)
        position += 1.0
    return order, np.asarray(x)


def success_figure(document: Mapping[str, Any], path: Path) -> Path:
    """Bar chart of success rates with 95 % Wilson intervals, one bar per policy, grouped by the
    kind of policy (``BAR_FAMILIES``); an agent run with several training seeds is one bar: the
    mean of its seeds' rates with the 95 % bootstrap interval over seeds, each seed's rate drawn
    as a dot."""
    rows = table_rows(document)
    families = [_bar_family(r) for r in rows]
    order, x = bar_positions(families)
    rows, families = [rows[i] for i in order], [families[i] for i in order]
    labels = [row_label(r) for r in rows]
    intervals = np.array([[100 * v for v in rate_interval(r)] for r in rows]).reshape(len(rows), 3)
    rate = intervals[:, 0]
    low = np.clip(rate - intervals[:, 1], 0.0, None)
    high = np.clip(intervals[:, 2] - rate, 0.0, None)
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * float(x[-1] + 1) + 2), 3.6))
    ax.bar(x, rate, color=[BAR_FAMILIES[f] for f in families], alpha=0.8)
    keys = [
        Patch(color=colour, alpha=0.8, label=family) for family, colour in BAR_FAMILIES.items() if family in families
    ]
    ax.errorbar(x, rate, yerr=np.vstack([low, high]), fmt="none", ecolor="black", capsize=4)
    across = False
    for j, (xi, s) in enumerate(zip(x, rows)):
        if "runs" in s:
            across = True
            per_seed = 100 * np.asarray(s["success_rate"]["per_seed"])
            spread = np.linspace(-0.2, 0.2, per_seed.size) if per_seed.size > 1 else np.zeros(1)
            ax.plot(xi + spread, per_seed, "o", ms=4, color="white", mec="black", mew=0.7, zorder=3)
            text = f"{len(s['seeds'])} seeds"
        else:
            text = f"{s['successes']}/{s['episodes']}"
        if rate[j] >= LOW_BAR:  # inside the bar, white
            ax.text(float(xi), 2, text, ha="center", va="bottom", fontsize=8, color="white")
        else:  # a low bar: above its interval, black
            ax.text(float(xi), rate[j] + high[j] + 1, text, ha="center", va="bottom", fontsize=8, color="black")
    ax.set_xticks(x, labels, rotation=30, ha="right")
    ax.set_ylim(0, 105)
    ax.set_ylabel("success rate [%]")
    note = "95 % Wilson intervals"
    if across:
        note += "; agents: mean of the seeds' rates, 95 % bootstrap over seeds (dots: the seeds)"
    ax.set_title(f"{document['protocol']}: {document['episodes']} episodes\n{note}", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(handles=keys, fontsize=7, loc="upper left", bbox_to_anchor=(1.005, 1.0))
    return _save(fig, path)


RULE_COLOURS = {"repush": "tab:blue", "fixed-10": "tab:orange", "fixed-20": "tab:green", "push-only": "tab:red"}
OTHER_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
SWEEP_FLOOR = 5.0  # [%]: policies below this at every level are named in the title, not drawn


AGENT_STYLES = (("black", "s"), ("dimgray", "^"), ("darkgray", "D"), ("black", "v"), ("dimgray", "P"))


SWEEP_LINES = {BEST: "-", PAPER: "--", OBJECT_FRAME: ":", OTHER: ":"}


def _sweep_style(label: str, aggregate: bool, colours: dict[str, str], agents: list[str]) -> dict[str, Any]:
    """A line's style by ``policy_kind``: a re-push rule's colour (``RULE_COLOURS``, else the next
    of ``OTHER_COLOURS``, kept in ``colours`` so that a rule's variants share it), solid for the
    -best planners, dashed for the paper's, dotted for the approach in the object's frame and for
    other policies (each its own colour); the agents black and greys, each its own marker (in the
    order of ``agents``, which grows)."""
    kind, rule = policy_kind(label, aggregate)
    if kind == AGENT:
        agents.append(label)
        colour, marker = AGENT_STYLES[(len(agents) - 1) % len(AGENT_STYLES)]
        return {"color": colour, "linestyle": "-", "marker": marker, "ms": 4}
    key = rule if rule is not None else label
    if key not in colours:
        taken = sum(1 for c in colours.values() if c in OTHER_COLOURS)
        colours[key] = RULE_COLOURS.get(key, OTHER_COLOURS[taken % len(OTHER_COLOURS)])
    return {"color": colours[key], "linestyle": SWEEP_LINES[kind], "marker": "o", "ms": 3}


def noise_sweep_figure(documents: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Success rate [%] with 95 % Wilson intervals against the push deflection std [deg] (the wheel
    slip grows in proportion), one line per policy present in every document (an agent run with
    several training seeds: the seeds' mean with its bootstrap interval)."""
    if len(documents) < 2:
        raise ValueError(f"noise_sweep_figure needs at least 2 protocols, got {len(documents)}")
    docs, series = noise_sweep(documents)
    labels = list(series)
    x = np.degrees([d["noise"]["push_deflection_std"] for d in docs])
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    low_ones: list[str] = []
    colours: dict[str, str] = {}
    agents: list[str] = []
    for k, label in enumerate(labels):
        intervals = 100 * np.array([rate_interval(r) for r in series[label]])
        rate = intervals[:, 0]
        if rate.max() < SWEEP_FLOOR:
            low_ones.append(label)
            continue
        low = np.clip(rate - intervals[:, 1], 0.0, None)
        high = np.clip(intervals[:, 2] - rate, 0.0, None)
        shift = (k - (len(labels) - 1) / 2) * 0.06  # [deg]: keep the interval bars apart
        style = _sweep_style(label, "runs" in series[label][0], colours, agents)
        ax.errorbar(x + shift, rate, yerr=np.vstack([low, high]), capsize=2, label=label, **style)
    ax.set_xticks(x, [f"{xi:g} deg\n{100 * d['noise']['wheel_slip_std']:g} %" for xi, d in zip(x, docs)])
    ax.set_xlabel("push deflection std / wheel slip std (per step)")
    across = any("runs" in series[label][0] for label in labels if label not in low_ones)
    ax.set_ylabel("success rate [%] (95 % Wilson" + ("; agents: 95 % bootstrap over seeds)" if across else ")"))
    title = f"success under noise: {', '.join(d['protocol'] for d in docs)} (same starts)"
    if low_ones:
        title += f"\nbelow {SWEEP_FLOOR:g} % everywhere, not drawn: {', '.join(low_ones)}"
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    if len(low_ones) < len(labels):
        ax.legend(fontsize=7, ncol=2, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _save(fig, path)


def phases(modes: Sequence[str]) -> list[tuple[int, int]]:
    """Split a mode sequence into phases: maximal runs of push, and of not-push (approaching).

    Returns (start, stop) index pairs, stop exclusive, covering the whole sequence.
    """
    spans: list[tuple[int, int]] = []
    start = 0
    for i in range(1, len(modes) + 1):
        if i == len(modes) or (modes[i] == "push") != (modes[start] == "push"):
            spans.append((start, i))
            start = i
    return spans


def _draw_world(ax: Any, goal: Sequence[float], params: PhysicsParams) -> None:
    size, half = params.workspace_size, 0.5 * params.goal_size
    ax.add_patch(Rectangle((0, 0), size, size, fill=False, lw=1.0, color="black"))
    ax.add_patch(Rectangle((goal[0] - half, goal[1] - half), 2 * half, 2 * half, color="gold", alpha=0.6))
    ax.set_xlim(-5, size + 5)
    ax.set_ylim(-5, size + 5)
    ticks = np.arange(0.0, size + 1e-9, 100.0 if size > 150 else 50.0)  # a few fixed ticks [mm]:
    names = [f"{t:g}" for t in ticks]  # each tick is several artists to draw
    ax.set_xticks(ticks, names)
    ax.set_yticks(ticks, names)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def trajectory_figure(
    trajectory: Mapping[str, Any], path: Path, title: str, params: PhysicsParams | None = None, max_panels: int = 6
) -> Path:
    """Fig. 10: the episode's phases side by side, robot and object drawn at every step."""
    path = Path(path)
    atomic_write_bytes(path, trajectory_png(trajectory, title, params, max_panels))
    return path


def trajectory_key(result: EpisodeResult) -> tuple[bool, int, int]:
    """Which episode of a policy's run is drawn, as in the paper's Fig. 10: the largest key, given
    to ``evaluate(..., record_best=trajectory_key)``. A successful episode first, among them the
    one with the most re-pushes, then the lowest protocol index; with no success, the protocol's
    first episode."""
    return (result.success, result.n_repush if result.success else 0, -result.index)


def draw_trajectory(task: tuple[EpisodeResult, str]) -> tuple[str, bytes]:
    """``(result, protocol name)`` -> ``(result.policy, trajectory_png)`` of its recorded
    trajectory: a task for any ``Backend``, so that the comparison draws on its workers. The title
    names the policy, the protocol, the episode and its outcome."""
    result, protocol = task
    if result.trajectory is None:
        raise ValueError(f"episode {result.index} of {result.policy!r} on {protocol} has no recorded trajectory")
    title = f"{result.policy} on {protocol}, {result.label}: " + ("success" if result.success else "failure")
    title += f", {result.n_repush} re-push(es)"
    return result.policy, trajectory_png(result.trajectory, title)


def trajectory_png(
    trajectory: Mapping[str, Any], title: str, params: PhysicsParams | None = None, max_panels: int = 6
) -> bytes:
    """``trajectory_figure``'s PNG file, as bytes (``memo_png``: drawn again only for new data)."""
    data = {key: np.asarray(value) for key, value in trajectory.items()}
    inputs = {"trajectory": data, "title": title, "params": params or PhysicsParams(), "max_panels": max_panels}
    return memo_png("trajectory", inputs, lambda: _png(_trajectory(trajectory, title, params, max_panels)))


def _trajectory(trajectory: Mapping[str, Any], title: str, params: PhysicsParams | None, max_panels: int) -> Any:
    params = params or PhysicsParams()
    robot = np.asarray(trajectory["robot"], dtype=float)
    obj = np.asarray(trajectory["object"], dtype=float)
    modes = list(trajectory["mode"])
    spans = phases(modes)
    if len(spans) > max_panels:  # keep the first ones, fold the rest into the last panel
        spans = spans[: max_panels - 1] + [(spans[max_panels - 1][0], spans[-1][1])]
    cols = len(spans)
    width = 3.1 * cols  # [in]
    legend = (
        "(robot: green approaching, blue pushing, teal dashed in re-push mode: off the object after a push; object red)"
    )
    heading = [line for text in (title, legend) for line in textwrap.wrap(text, int(width * 13))]
    top = 0.35 + 0.16 * len(heading)  # [in] above the panels: the heading and the panels' titles
    height = 3.0 + top
    fig, axes = plt.subplots(1, cols, figsize=(width, height), squeeze=False)
    # A fixed layout [in from the edges], so the PNG is drawn once (no tight bounding-box pass).
    fig.subplots_adjust(left=0.55 / width, right=1 - 0.1 / width, bottom=0.5 / height, top=1 - top / height,
                        wspace=0.6 / 3.1)  # fmt: skip
    for k, (ax, (a, b)) in enumerate(zip(axes[0], spans)):
        _draw_world(ax, trajectory["goal"], params)
        if a > 0:  # where the previous phases went, faint
            ax.plot(obj[: a + 1, 0], obj[: a + 1, 1], color=OBJECT_COLOUR, alpha=0.25, lw=1)
            ax.plot(robot[: a + 1, 0], robot[: a + 1, 1], color="grey", alpha=0.4, lw=1)
        # Every step's robot (with its heading) and object, as three collections (one artist each).
        colours = [MODE_COLOURS.get(m, "grey") for m in modes[a:b]]
        pose = robot[a:b]
        tips = pose[:, :2] + params.robot_radius * np.stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])], axis=1)
        robots = [Circle((x, y), params.robot_radius) for x, y in pose[:, :2]]
        objects = [Circle((x, y), params.object_radius) for x, y in obj[a:b]]
        lines = [MODE_LINES.get(m, "-") for m in modes[a:b]]
        ax.add_collection(
            PatchCollection(robots, facecolors="none", edgecolors=colours, linewidths=0.6, linestyles=lines)
        )
        ticks = list(np.stack([pose[:, :2], tips], axis=1))  # a segment per step: centre to heading tip
        ax.add_collection(LineCollection(ticks, colors=colours, linewidths=0.6))
        ax.add_collection(PatchCollection(objects, facecolors="none", edgecolors=OBJECT_COLOUR, linewidths=0.6))
        phase_modes = sorted(set(modes[a:b]))
        steps = f"step {a}" if b - 1 == a else f"steps {a}-{b - 1}"
        ax.set_title(f"({chr(ord('a') + k)}) {steps}: {'/'.join(phase_modes)}", fontsize=8)
        ax.set_xlabel("x [mm]", fontsize=7)
        if k == 0:
            ax.set_ylabel("y [mm]", fontsize=7)
    fig.suptitle("\n".join(heading), fontsize=9, y=1 - 0.06 / height, va="top")
    return fig


@_memo_file("particles")
def particles_figure(
    robot_paths: np.ndarray | None,
    object_paths: np.ndarray,
    goal: Sequence[float],
    path: Path,
    title: str,
    params: PhysicsParams | None = None,
    every: int = 2,
) -> Path:
    """Fig. 8: particle positions of the object ('+') at every ``every``-th step of a push.

    ``object_paths``: (T + 1, N, 2) object centres of N particles over T steps [mm];
    ``robot_paths``: (T + 1, N, 2) or None.
    """
    params = params or PhysicsParams()
    fig, ax = plt.subplots(figsize=(5.0, 4.2))
    _draw_world(ax, goal, params)
    steps = object_paths.shape[0]
    cmap = plt.get_cmap("viridis")
    colours = cmap(np.linspace(0, 1, steps))
    for t in range(0, steps, every):
        ax.plot(object_paths[t, :, 0], object_paths[t, :, 1], "+", ms=3, color=colours[t])
    if robot_paths is not None:
        ax.plot(robot_paths[:, :, 0].mean(axis=1), robot_paths[:, :, 1].mean(axis=1), color="tab:blue", lw=1,
                label="the robot's mean path")  # fmt: skip
        ax.legend(fontsize=7, loc="upper left")
    scale = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(0, steps - 1))
    fig.colorbar(scale, ax=ax, fraction=0.046, pad=0.04, label=f"push step (every {every}: the object's particles +)")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    return _save(fig, path)


THRESHOLD_SCALE_DEG = 30.0  # [deg]: one threshold colour scale for every value map, so that maps compare


@_memo_file("value-map")
def value_map_figure(
    r_mm: np.ndarray, phi_rad: np.ndarray, value: np.ndarray, threshold_rad: np.ndarray, path: Path, title: str
) -> Path:
    """Fig. 9: V(r_i, phi_j) [steps] and the chosen threshold phi_a(r_i, phi_j) [deg]."""
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 3.8), gridspec_kw={"wspace": 0.45})
    extent = (np.degrees(phi_rad[0]), np.degrees(phi_rad[-1]), r_mm[0], r_mm[-1])
    finite = value[np.isfinite(value)]
    top = float(finite.max()) if finite.size else 1.0
    # a band of cells at the cost cap (a row or a column's worth or more), with others below it
    saturated = bool(finite.size) and (finite == top).sum() >= min(value.shape) and bool((finite < top).any())
    if saturated:  # the scale from the others, which the band would wash out
        top = float(finite[finite < top].max())
    im = axes[0].imshow(value, origin="lower", aspect="auto", extent=extent, cmap="magma_r", vmin=0.0, vmax=top)
    label = "expected cost V [steps]"
    if saturated:
        label += f"\n(darkest: the costliest cells, V = {finite.max():.0f})"
    fig.colorbar(im, ax=axes[0], label=label, extend="max" if saturated else "neither")
    axes[0].set_title("value V(r, phi)", fontsize=9)
    shown = np.where(np.isfinite(threshold_rad), np.degrees(threshold_rad), np.nan)
    top = max(THRESHOLD_SCALE_DEG, float(np.nanmax(shown)) if np.isfinite(shown).any() else 0.0)
    im2 = axes[1].imshow(shown, origin="lower", aspect="auto", extent=extent, cmap="viridis", vmin=0.0, vmax=top)
    fig.colorbar(im2, ax=axes[1], label="threshold phi_a [deg]")
    axes[1].set_title("re-push threshold phi_a(r, phi) (white: never)", fontsize=9)
    for ax in axes:
        ax.set_xlabel("spread phi [deg]")
        ax.set_ylabel("distance to goal r [mm]")
    fig.suptitle(title, fontsize=9)
    return _save(fig, path)


PROTOCOL_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:gray")


def threshold_sweep_figure(documents: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Left: success rate [%] (95 % Wilson) of each fixed threshold against phi_a [deg]; right:
    mean cost per episode [steps] (minus the return: time, a failure also paying its cost). One
    colour per protocol; "never" (``document["never"]``, push-only) at the right end; the
    reference (the value-based rule, ``document["reference"]``) as a dashed level line with its
    interval shaded."""
    if not documents:
        raise ValueError("threshold_sweep_figure needs at least one protocol")
    for d in documents:
        labels = [s["policy"] for s in d["summary"]]
        if d["reference"] not in labels:
            raise ValueError(f"threshold_sweep_figure: {d['protocol']}: reference {d['reference']!r} not in {labels}")
    finite = sorted({float(phi) for d in documents for phi in d["phi_a"].values()})  # [rad]
    position = {phi: float(i) for i, phi in enumerate(finite)}  # evenly spaced: thresholds cluster at 5-15 deg
    never_x = float(len(finite))  # where "never" (push-only) is drawn, if any document has it
    fig, (ax_rate, ax_cost) = plt.subplots(1, 2, figsize=(12.0, 4.6))
    fig.subplots_adjust(wspace=0.3)
    for k, d in enumerate(documents):
        colour = PROTOCOL_COLOURS[k % len(PROTOCOL_COLOURS)]
        rows = {s["policy"]: s for s in d["summary"]}
        at = {label: position[float(phi)] for label, phi in d["phi_a"].items()}
        if d.get("never"):
            at[d["never"]] = never_x
        points = sorted(((phi, rows[label]) for label, phi in at.items() if label in rows), key=lambda p: p[0])
        x = np.array([p for p, _ in points])
        rate = np.array([100 * s["success_rate"] for _, s in points])
        low = np.clip(rate - np.array([100 * s["wilson_low"] for _, s in points]), 0.0, None)
        high = np.clip(np.array([100 * s["wilson_high"] for _, s in points]) - rate, 0.0, None)
        ax_rate.errorbar(
            x, rate, yerr=np.vstack([low, high]), marker="o", ms=3, capsize=2, color=colour, label=d["protocol"]
        )
        ax_cost.plot(x, [-s["mean_return"] for _, s in points], marker="o", ms=3, color=colour, label=d["protocol"])
        ref = rows[d["reference"]]
        ax_rate.axhline(100 * ref["success_rate"], color=colour, linestyle="--", linewidth=1)
        ax_rate.axhspan(100 * ref["wilson_low"], 100 * ref["wilson_high"], color=colour, alpha=0.08)
        ax_cost.axhline(-ref["mean_return"], color=colour, linestyle="--", linewidth=1)
    ticks, names = list(position.values()), [f"{np.degrees(t):g}" for t in finite]
    if any(d.get("never") for d in documents):
        ticks, names = [*ticks, never_x], [*names, "never"]
    for ax in (ax_rate, ax_cost):
        ax.set_xticks(ticks, names)
        ax.set_xlabel("fixed re-push threshold phi_a [deg] (evenly spaced, not to scale)")
        ax.grid(alpha=0.3)
    ax_rate.set_ylabel("success rate [%] (95 % Wilson interval)")
    ax_cost.set_ylabel("mean cost per episode [steps] (failure: + its cost; log scale)")
    ax_cost.set_yscale("log")
    ax_cost.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)))
    ax_cost.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax_cost.yaxis.set_minor_formatter(NullFormatter())
    refs = sorted({d["reference"] for d in documents})
    ax_rate.set_title(f"success; dashed: {', '.join(refs)} (its interval shaded)", fontsize=9)
    ax_cost.set_title(f"time, failures included (lower is better); dashed: {', '.join(refs)}", fontsize=9)
    handles, names = ax_cost.get_legend_handles_labels()
    fig.legend(handles, names, fontsize=8, loc="lower center", ncol=len(documents), bbox_to_anchor=(0.5, -0.06))
    return _save(fig, path)
