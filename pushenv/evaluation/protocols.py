"""Evaluation protocols as data: fixed lists of (seed, reset options) of one scenario.

Every policy of a comparison runs on exactly these episodes, so their outcomes pair up for the
exact tests of ``stats``. Seeds are fixed and documented (docs/evaluation.md) and never overlap
the agents' training seeds, which are all below ``EVAL_SEED_FLOOR``.

=================  ========  ========  ==================================================
name               scenario  episodes  episodes
=================  ========  ========  ==================================================
``paper``          paper     21        seed i, phi_0 = i - 10 deg (i = 0..20): Table 2
``random``         random    500       seeds 10_000 .. 10_499
``noisy``          noisy     500       seeds 20_000 .. 20_499
``noisy-2x``       noisy     500       the starts of ``noisy``, at twice its noise (10 %, 10 deg)
``noisy-3x``       noisy     500       the starts of ``noisy``, at three times its noise (15 %, 15 deg)
``noisy-4x``       noisy     500       the starts of ``noisy``, at four times its noise (20 %, 20 deg)
``random-small``   random    50        the first 50 episodes of ``random``
``noisy-small``    noisy     50        the first 50 episodes of ``noisy``
``paper-small``    paper     5         phi_0 = -10, -5, 0, 5, 10 deg (seeds 0, 5, 10, 15, 20)
``paper-offgrid``  paper     50        seeds 100..149, phi_0 uniform in [-10, 10] deg, not whole degrees
``noisy-2x-small`` noisy     50        the first 50 of ``noisy-2x`` (``-3x-small``, ``-4x-small`` too)
=================  ========  ========  ==================================================

``noisy``, ``noisy-2x``, ``noisy-3x`` and ``noisy-4x`` are a noise sweep: the same seeds, so the
same 500 starts (a reset draws the start before any noise), at 1 to 4 times the ``noisy``
scenario's wheel slip and push deflection (a protocol's ``noise`` overrides its scenario's, for the env and
for the planners that model noise). Where the default noise leaves almost no failure, the
harsher levels show whether the policies still differ.

``paper-offgrid`` asks whether a result on ``paper`` depends on its 21 whole-degree starts: the
same start, the object at 50 angles drawn from the same range by ``numpy.random.default_rng(2026)``
(uniform, each at least 0.05 deg from a whole degree, redrawn otherwise), in the order drawn.

500 episodes tell a 71 % success rate from 57 % with room to spare (a two-sided test at 5 % with 80 %
power needs about 185 per policy); the ``-small`` ones are for smoke runs (``--quick``) and tests.
The seeded protocols (``SEEDED``) take any number of episodes up to ``MAX_EPISODES``
(``get_protocol(name, episodes)``, the commands' ``--episodes``), the seeds following on
(``random`` with 2000: seeds 10_000 .. 11_999), for questions that 500 cannot decide.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pushenv.scenarios import NOISY_DEFAULT, SCENARIOS, NoiseConfig, paper_start

__all__ = [
    "COMPARISON_PROTOCOLS",
    "EVAL_SEED_FLOOR",
    "Episode",
    "Protocol",
    "PROTOCOLS",
    "DEFAULT_EPISODES",
    "MAX_EPISODES",
    "QUICK_VARIANT",
    "SEEDED",
    "get_protocol",
    "offgrid_angles",
    "scaled_noise",
    "protocol_names",
]

EVAL_SEED_FLOOR = 10_000  # every evaluation seed of a random/noisy protocol is >= this; training uses < 10_000
DEFAULT_EPISODES = 500  # episodes of each seeded protocol unless resized (``get_protocol(name, episodes)``)
MAX_EPISODES = 10_000  # random's seeds then end at 19_999, below noisy's first
RANDOM_SEEDS = range(10_000, 10_000 + DEFAULT_EPISODES)
NOISY_SEEDS = range(20_000, 20_000 + DEFAULT_EPISODES)


@dataclass(frozen=True)
class Episode:
    """One episode of a protocol: ``env.reset(seed=seed, options=options)``."""

    seed: int
    options: Mapping[str, Any] | None = None
    label: str = ""  # what the episode is, for tables and figures (e.g. "phi0=+3deg")

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"Episode.seed must be a non-negative int, got {self.seed!r}")
        if self.options is not None and not isinstance(self.options, Mapping):
            raise TypeError(f"Episode.options must be a mapping or None, got {type(self.options).__name__}")


@dataclass(frozen=True)
class Protocol:
    """A named, fixed list of episodes of one scenario."""

    name: str
    scenario: str
    episodes: tuple[Episode, ...] = field(repr=False)
    description: str = ""
    noise: NoiseConfig | None = None  # the world's noise; None: the scenario's

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f"Protocol {self.name!r}: unknown scenario {self.scenario!r}; known: {sorted(SCENARIOS)}")
        if self.noise is not None and not isinstance(self.noise, NoiseConfig):
            raise TypeError(f"Protocol {self.name!r}: noise must be a NoiseConfig or None, got {self.noise!r}")
        if not self.episodes:
            raise ValueError(f"Protocol {self.name!r} has no episodes")
        seeds = [e.seed for e in self.episodes]
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"Protocol {self.name!r} repeats a seed")

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def world_noise(self) -> NoiseConfig:
        """The noise the episodes run under: the protocol's, else its scenario's."""
        return self.noise if self.noise is not None else SCENARIOS[self.scenario].noise

    def subset(self, name: str, indices: tuple[int, ...], description: str = "") -> Protocol:
        """A smaller protocol made of some of these episodes (same seeds, options and noise)."""
        return Protocol(name, self.scenario, tuple(self.episodes[i] for i in indices), description, self.noise)


def scaled_noise(scale: float, base: NoiseConfig = NOISY_DEFAULT) -> NoiseConfig:
    """``base`` with both standard deviations multiplied by ``scale`` (>= 0)."""
    if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale >= 0):
        raise ValueError(f"noise scale must be a finite number >= 0, got {scale!r}")
    return NoiseConfig(base.wheel_slip_std * scale, base.push_deflection_std * scale)


def _paper() -> Protocol:
    episodes = tuple(
        Episode(seed=i, options=paper_start(math.radians(d)), label=f"phi0={d:+d}deg")
        for i, d in enumerate(range(-10, 11))
    )
    return Protocol("paper", "paper", episodes, "§5.1 / Table 2: phi_0 = -10..10 deg, 21 episodes")


OFFGRID_SEED = 2026  # numpy generator seed of paper-offgrid's angles
OFFGRID_EPISODES = 50
OFFGRID_FIRST_SEED = 100  # episode seeds 100..149 (the paper protocol's are 0..20)
OFFGRID_MIN_GAP = 0.05  # [deg]: an angle closer than this to a whole degree is redrawn


def offgrid_angles(n: int = OFFGRID_EPISODES, seed: int = OFFGRID_SEED) -> list[float]:
    """``n`` angles [deg] uniform in [-10, 10], each at least ``OFFGRID_MIN_GAP`` from a whole degree."""
    rng = np.random.default_rng(seed)
    angles: list[float] = []
    while len(angles) < n:
        d = float(rng.uniform(-10.0, 10.0))
        if abs(d - round(d)) >= OFFGRID_MIN_GAP:
            angles.append(d)
    return angles


def _paper_offgrid() -> Protocol:
    episodes = tuple(
        Episode(seed=OFFGRID_FIRST_SEED + i, options=paper_start(math.radians(d)), label=f"phi0={d:+.2f}deg")
        for i, d in enumerate(offgrid_angles())
    )
    return Protocol(
        "paper-offgrid", "paper", episodes, "the paper's start at 50 phi_0 in -10..10 deg that are not whole degrees"
    )


def _seeded(name: str, scenario: str, seeds: range) -> Protocol:
    episodes = tuple(Episode(seed=s, label=f"seed={s}") for s in seeds)
    return Protocol(name, scenario, episodes, f"{scenario} scenario, seeds {seeds.start}..{seeds.stop - 1}")


def _noisier(noisy: Protocol, scale: int) -> Protocol:
    noise = scaled_noise(scale)
    description = (
        f"noisy's starts at {scale}x its noise ({100 * noise.wheel_slip_std:g} % wheel slip, "
        f"{math.degrees(noise.push_deflection_std):g} deg push deflection)"
    )
    return Protocol(f"noisy-{scale}x", noisy.scenario, noisy.episodes, description, noise)


def _build() -> dict[str, Protocol]:
    paper = _paper()
    random = _seeded("random", "random", RANDOM_SEEDS)
    noisy = _seeded("noisy", "noisy", NOISY_SEEDS)
    small = tuple(range(50))
    protocols = {
        "paper": paper,
        "random": random,
        "noisy": noisy,
        "paper-small": paper.subset("paper-small", (0, 5, 10, 15, 20), "paper at phi_0 = -10, -5, 0, 5, 10 deg"),
        "paper-offgrid": _paper_offgrid(),
        "random-small": random.subset("random-small", small, "the first 50 episodes of random"),
        "noisy-small": noisy.subset("noisy-small", small, "the first 50 episodes of noisy"),
    }
    for scale in NOISE_SWEEP:
        harsher = _noisier(noisy, scale)
        protocols[harsher.name] = harsher
        protocols[f"{harsher.name}-small"] = harsher.subset(
            f"{harsher.name}-small", small, f"the first 50 episodes of {harsher.name}"
        )
    return protocols


NOISE_SWEEP = (2, 3, 4)  # multiples of the noisy scenario's noise with a protocol of their own
PROTOCOLS: dict[str, Protocol] = _build()
COMPARISON_PROTOCOLS = ("paper", "random", "noisy", "noisy-2x", "noisy-3x", "noisy-4x")  # the main job's
QUICK_VARIANT = {name: f"{name}-small" for name in COMPARISON_PROTOCOLS if name != "paper"}  # what --quick runs


# The seeded protocols, which take any number of episodes: (scenario, first seed, noise multiple or None).
SEEDED: dict[str, tuple[str, int, int | None]] = {
    "random": ("random", RANDOM_SEEDS.start, None),
    "noisy": ("noisy", NOISY_SEEDS.start, None),
    **{f"noisy-{scale}x": ("noisy", NOISY_SEEDS.start, scale) for scale in NOISE_SWEEP},
}


def protocol_names() -> list[str]:
    return list(PROTOCOLS)


def get_protocol(name: str, episodes: int | None = None) -> Protocol:
    """The protocol called ``name``; ValueError listing the known ones otherwise.

    ``episodes``: for a seeded protocol (``SEEDED``: ``random``, ``noisy``, ``noisy-2x`` ..
    ``noisy-4x``), that many episodes, 1 to ``MAX_EPISODES``, with the seeds following on from
    its first (so its first 500 are the default protocol's); None: the protocol as listed.
    ValueError for any other protocol or count.
    """
    try:
        protocol = PROTOCOLS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown protocol {name!r}; choose from {protocol_names()}") from None
    if episodes is None or (type(episodes) is int and episodes == len(protocol)):
        return protocol
    if name not in SEEDED:
        raise ValueError(
            f"protocol {name!r} has a fixed set of {len(protocol)} episodes; a number of episodes applies to "
            f"the seeded protocols {list(SEEDED)} only"
        )
    integer = isinstance(episodes, numbers.Integral) and not isinstance(episodes, (bool, np.bool_))
    if not integer or not 1 <= episodes <= MAX_EPISODES:
        raise ValueError(f"episodes must be an integer from 1 to {MAX_EPISODES}, got {episodes!r}")
    episodes = int(episodes)
    scenario, first, scale = SEEDED[name]
    sized = _seeded(name, scenario, range(first, first + episodes))
    return sized if scale is None else _noisier(sized, scale)
