"""Training configuration: frozen dataclasses that map one-to-one onto SB3's constructor arguments.

``PPOConfig`` and ``DQNConfig`` hold the algorithm's hyperparameters with the defaults chosen for
pushenv (the reasons are in the comments); ``TrainConfig`` holds the run (algorithm, scenario,
budget, seeds, evaluation, shaping, output directory). All validate on creation and raise
``ValueError`` naming the bad field. The resolved configuration is saved as JSON beside every
model (``config_to_dict``), so a model file always says how it was made.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from pushenv.scenarios import SCENARIOS
from pushenv.world import SHAPING_TARGETS

FUSED_ADAM = {"fused": True}  # torch's one-kernel Adam on CPU: ~20 % faster optimizer steps on these small nets
ACTIVATIONS = ("relu", "tanh")  # PPOConfig.activation (DQN's Q-network is SB3's, ReLU)
LR_SCHEDULES = ("constant", "linear")  # {PPO,DQN}Config.lr_schedule: constant, or decayed to 0 at the budget
ALGOS = ("ppo", "dqn")  # the algorithms, and the names of their shipped agents (agents.AGENT_NAMES)
RL_EXTRA = 'pip install "pushenv[rl]"'  # what brings stable-baselines3 and torch
MAX_SEED = 2**32 - 1  # SB3 seeds numpy's global generator with it (np.random.seed: 0 .. 2**32 - 1)
MAX_LAYERS, MAX_WIDTH = 8, 4096  # a network's hidden layers and units (the loader's bound on a model file too)


def _check_positive_int(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
            raise ValueError(f"{type(obj).__name__}.{name} must be a positive integer, got {value!r}")


def _check_range(obj: Any, name: str, low: float, high: float, *, low_open: bool = False) -> None:
    value = getattr(obj, name)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (low < value if low_open else low <= value) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ValueError(f"{type(obj).__name__}.{name} must be in {bracket}{low}, {high}], got {value!r}")


def _check_net_arch(obj: Any) -> None:
    arch = obj.net_arch
    ok = isinstance(arch, tuple) and 0 < len(arch) <= MAX_LAYERS
    if not (ok and all(isinstance(n, int) and not isinstance(n, bool) and 0 < n <= MAX_WIDTH for n in arch)):
        raise ValueError(
            f"{type(obj).__name__}.net_arch must be 1..{MAX_LAYERS} layers of 1..{MAX_WIDTH} units (ints, not bools), "
            f"got {arch!r}"
        )


def going_on_cost(gamma: float, horizon: int | None = None) -> float:
    """The discounted cost [steps] of going on without ever ending: -1 a step for ``horizon`` steps,
    (1 - gamma**horizon) / (1 - gamma), or for ever (``horizon=None``: a step limit whose value is
    bootstrapped), 1 / (1 - gamma); infinite for gamma = 1 without a horizon. ValueError on a gamma
    outside [0, 1] or a horizon that is not a positive integer."""
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be a number in [0, 1], got {gamma!r}")
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, int) or horizon <= 0):
        raise ValueError(f"horizon must be a positive integer of steps or None (bootstrapped), got {horizon!r}")
    if horizon is None:
        return math.inf if gamma == 1.0 else 1.0 / (1.0 - gamma)
    return float(horizon) if gamma == 1.0 else (1.0 - gamma**horizon) / (1.0 - gamma)


def failure_margin(gamma: float, failure_cost: float, horizon: int | None = None) -> float:
    """How much worse [steps] failing on the next step is than the worst way of going on, from any state.

    Failing earns -(1 + failure_cost) and ends the episode; going on earns at worst -1 a step,
    ``going_on_cost(gamma, horizon)`` in all. Both futures follow the same history, which is
    discounted alike, so margin > 0 is the invariant **any failure is worth less than any episode
    that goes on** (an episode cut by a bootstrapped step limit included), at every step: with
    the limit bootstrapped it reads failure_cost > gamma / (1 - gamma). Potential-based shaping
    (Phi = 0 at termination, the agent's gamma) adds the same -Phi(s) to both futures when the
    limit is bootstrapped, and under a terminal limit of ``horizon`` steps when Phi is 0 at the
    cut too (``pushenv_agents.vec_wrappers.TerminalTimeLimit``), so it leaves the margin as it is.
    """
    if isinstance(failure_cost, bool) or not isinstance(failure_cost, (int, float)) or not math.isfinite(failure_cost):
        raise ValueError(f"failure_cost must be a finite number of steps, got {failure_cost!r}")
    if failure_cost < 0:
        raise ValueError(f"failure_cost must be >= 0 steps, got {failure_cost!r}")
    return 1.0 + float(failure_cost) - going_on_cost(gamma, horizon)


def check_failure_invariant(gamma: float, failure_cost: float, horizon: int | None = None) -> float:
    """``failure_margin`` if it is positive; else a ValueError saying what a failure and going on are worth."""
    margin = failure_margin(gamma, failure_cost, horizon)
    if margin > 0:
        return margin
    limit = "the step limit bootstrapped" if horizon is None else f"a terminal limit of {horizon} steps"
    needed = going_on_cost(gamma, horizon) - 1.0
    raise ValueError(
        f"failure cost {failure_cost:g} at gamma {gamma:g} with {limit}: failing on the next step is worth "
        f"{-(1.0 + failure_cost):g} and going on without ending {-going_on_cost(gamma, horizon):.6g}, so a failure "
        f"is not worth less than every episode that goes on; it needs failure_cost > {needed:.6g} steps"
    )


def _check_lr_schedule(config: Any) -> None:
    if config.lr_schedule not in LR_SCHEDULES:
        name = type(config).__name__
        raise ValueError(f"{name}.lr_schedule must be one of {LR_SCHEDULES}, got {config.lr_schedule!r}")


def _apply_lr_schedule(kwargs: dict[str, Any]) -> None:
    """Turn the ``lr_schedule`` entry of SB3 keyword arguments into the ``learning_rate`` SB3 takes."""
    if kwargs.pop("lr_schedule") == "linear":  # SB3 calls it with the progress remaining, 1 -> 0
        from stable_baselines3.common.utils import LinearSchedule

        kwargs["learning_rate"] = LinearSchedule(kwargs["learning_rate"], 0.0, 1.0)


@dataclass(frozen=True)
class PPOConfig:
    """``stable_baselines3.PPO`` arguments (names as SB3's)."""

    learning_rate: float = 3e-4  # SB3/Schulman default; stable with Adam on small MLPs
    lr_schedule: str = "constant"  # "linear": SB3's LinearSchedule from learning_rate to 0 over the run's
    # budget (CleanRL's anneal_lr); screened against the constant rate on 20 seeds (docs/agents.md)
    n_steps: int = 32  # rollout per env; x 64 native envs = 2048 steps per update, ~40 paper episodes
    batch_size: int = 512  # 4 minibatches per epoch of a 2048-step rollout (256 learned no better per
    # env step on random and cost more per step; 1024 with 5 epochs learned ~2x slower: docs/agents.md)
    n_epochs: int = 10  # SB3 default
    gamma: float = 0.999  # see DQNConfig.gamma
    gae_lambda: float = 0.95  # SB3 default
    clip_range: float = 0.2  # SB3 default
    ent_coef: float = 0.003  # a little entropy bonus; 0.01 kept the policy near uniform over the 20 motions
    vf_coef: float = 0.5  # SB3 default
    max_grad_norm: float = 0.5  # SB3 default
    net_arch: tuple[int, ...] = (128, 128)  # separate pi and vf MLPs: ~41k weights, a ~0.5 MB zip. On held-out
    # random episodes 64-64 tanh seeds spread over 94-98.5 % after 1 M steps; 128-128 ReLU ones reached
    # 96.7-98.3 % after 800 k, and one seed of five collapsed (0.3 %: docs/agents.md)
    activation: str = "relu"  # of the hidden layers, "relu" or "tanh" (SB3's PPO default). At 128-128, ReLU
    # learned about 2x faster per env step than tanh and made an update cheaper (docs/agents.md)

    def __post_init__(self) -> None:
        _check_positive_int(self, "n_steps", "batch_size", "n_epochs")
        _check_range(self, "learning_rate", 0.0, 1.0, low_open=True)
        for name in ("gamma", "gae_lambda"):
            _check_range(self, name, 0.0, 1.0)
        _check_range(self, "clip_range", 0.0, 1.0, low_open=True)
        for name in ("ent_coef", "vf_coef", "max_grad_norm"):
            _check_range(self, name, 0.0, 1e6)
        _check_net_arch(self)
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"PPOConfig.activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        _check_lr_schedule(self)

    def to_sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``PPO(policy, env, **kwargs)`` (imports torch for the activation)."""
        kwargs = dataclasses.asdict(self)
        _apply_lr_schedule(kwargs)
        arch = list(kwargs.pop("net_arch"))
        policy_kwargs: dict[str, Any] = {"net_arch": {"pi": arch, "vf": arch}, "optimizer_kwargs": FUSED_ADAM}
        if kwargs.pop("activation") == "relu":  # tanh is SB3's default: its files keep a plain-JSON policy_kwargs
            import torch.nn

            policy_kwargs["activation_fn"] = torch.nn.ReLU
        kwargs["policy_kwargs"] = policy_kwargs
        return kwargs


@dataclass(frozen=True)
class DQNConfig:
    """``stable_baselines3.DQN`` arguments (names as SB3's)."""

    learning_rate: float = 2e-4  # 1e-4 (SB3's) learned slower; 5e-4 oscillated between 0 and 86 %
    lr_schedule: str = "constant"  # "linear": SB3's LinearSchedule from learning_rate to 0 over the run's
    # budget, as PPOConfig's: meant to shrink the late updates' noise behind the greedy loops
    # (docs/results/dqn_lr_screen.md)
    buffer_size: int = 300_000  # a whole paper run (48 MB: two float64 observations per step); 100 k made no difference
    learning_starts: int = 5_000  # fill the buffer with ~50 random episodes first
    batch_size: int = 128
    tau: float = 1.0  # hard target updates (SB3 default)
    gamma: float = 0.999  # the shaping's gamma too: with Phi ~ -300..0 mm, standing still earns
    # w (1 - gamma) |Phi| / 10 mm of shaping per step; at 0.99 and w = 10 that beat the -1 step cost
    # and both agents learned to dawdle until the time limit; at 0.999 it is <= 0.3 < 1
    train_freq: int = 1  # per vec-env step: with 8 envs and 2 gradient steps, one per 4 env steps
    gradient_steps: int = 2  # (one per 8 env steps with batch 256 learned ~3x slower per env step)
    n_steps: int = 5  # n-step returns: with gamma 0.999, 1-step targets learned too slowly that
    # looping (turning back and forth) is bad, and the greedy policy collapsed into loops
    target_update_interval: int = 10_000  # env steps between hard target updates (2000 oscillated more)
    exploration_fraction: float = 0.1  # epsilon decays over the first 10 % of the budget (shaping guides)
    exploration_initial_eps: float = 1.0
    exploration_final_eps: float = 0.05
    max_grad_norm: float = 10.0  # SB3 default
    net_arch: tuple[int, ...] = (128, 128)  # one Q network (+ target); ~20k weights
    average_window: int = 50_000  # env steps: the evaluations (and so the shipped model) use an exponential
    # moving average of the Q network's weights over about this many env steps (0: the network as it is;
    # not an SB3 argument: agents.callbacks.AveragedQNetwork). Each snapshot of the network has its own
    # near-ties that trap the greedy policy in 2-cycles; on random (seeds 0, 1) the average ended 8 and 18
    # of 500 held-out episodes at the step limit where the network itself ended 20 and 40 (docs/results/dqn_loops.md)

    def __post_init__(self) -> None:
        _check_positive_int(
            self, "buffer_size", "batch_size", "train_freq", "gradient_steps", "n_steps", "target_update_interval"
        )
        window = self.average_window
        if isinstance(window, bool) or not isinstance(window, int) or window < 0:
            raise ValueError(f"DQNConfig.average_window must be an integer >= 0 (env steps), got {window!r}")
        if (
            isinstance(self.learning_starts, bool)
            or not isinstance(self.learning_starts, int)
            or self.learning_starts < 0
        ):
            raise ValueError(f"DQNConfig.learning_starts must be an integer >= 0, got {self.learning_starts!r}")
        _check_range(self, "learning_rate", 0.0, 1.0, low_open=True)
        _check_range(self, "tau", 0.0, 1.0, low_open=True)
        for name in ("gamma", "exploration_fraction", "exploration_initial_eps", "exploration_final_eps"):
            _check_range(self, name, 0.0, 1.0)
        _check_range(self, "max_grad_norm", 0.0, 1e6, low_open=True)
        _check_net_arch(self)
        _check_lr_schedule(self)

    def to_sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``DQN(policy, env, **kwargs)`` (``average_window`` is the callbacks')."""
        kwargs = dataclasses.asdict(self)
        kwargs.pop("average_window")
        _apply_lr_schedule(kwargs)
        kwargs["policy_kwargs"] = {"net_arch": list(kwargs.pop("net_arch")), "optimizer_kwargs": FUSED_ADAM}
        return kwargs


# -- the recipe: what a run gets when these are not given ----------------------------------------

RECIPE_N_ENVS = {"ppo": 64, "dqn": 8}  # native sub-envs (PPO: 64 x 32-step rollouts; DQN: see train_freq)
# Episodes of each evaluation that selects the model, 500 for both from a 20-seed screen each:
# PPO's docs/results/selection_screen.md (the same runs' held-out median 97.5 % against 97.4 % with
# 100, a nil effect that passed its rule); DQN's docs/results/dqn_selection_screen.md (79 of 10 000
# held-out episodes cut by the step limit against 127 with 100, median 98.5 % against 98.0 %)
RECIPE_EVAL_EPISODES = {"ppo": 500, "dqn": 500}
RECIPE_TIMESTEPS = {
    ("ppo", "paper"): 500_000,
    ("ppo", "random"): 800_000,
    ("ppo", "noisy"): 800_000,
    ("dqn", "paper"): 300_000,
    ("dqn", "random"): 700_000,  # ~3 min a seed on a quiet machine; on held-out episodes 700 k gave a
    # median seed of 95.7 %, 600 k 94.7 %
    ("dqn", "noisy"): 600_000,
}
RECIPE_NOISE_SCALES = (1.0, 4.0)  # noise-trained agents: each episode at 1x to 4x the noisy scenario's
# noise, the range of the noise-sweep protocols (noisy .. noisy-4x), so one model serves all four
NEAR_WALL_SCENARIOS = ("random", "noisy")  # whose starts are drawn whole (paper's robot and goal are fixed)
assert set(RECIPE_TIMESTEPS) == {(a, s) for a in ALGOS for s in SCENARIOS}

ALGO_CONFIGS: dict[str, type[PPOConfig] | type[DQNConfig]] = {"ppo": PPOConfig, "dqn": DQNConfig}
assert tuple(ALGO_CONFIGS) == ALGOS


@dataclass(frozen=True)
class TrainConfig:
    """One training run. ``algo_config`` is a ``PPOConfig`` or ``DQNConfig`` (default by ``algo``)."""

    algo: str = "ppo"
    scenario: str = "paper"  # training scenario ("paper", "random" or "noisy")
    total_timesteps: int | None = None  # env steps over all training envs; None: the recipe's (RECIPE_TIMESTEPS)
    n_envs: int | None = None  # parallel training envs; None: the recipe's (RECIPE_N_ENVS)
    seed: int = 0  # seeds torch, numpy, the training envs (seed + rank) and the eval env (seed + 5_000)
    eval_freq: int = 25_000  # env steps between evaluations (learning-curve points, candidate models)
    n_eval_episodes: int | None = None  # evaluation episodes per point, on the unshaped env; None: the
    # recipe's (RECIPE_EVAL_EPISODES). With the native env the same episodes (seeds seed + 5000 + i,
    # one per sub-env) at every point, so the best model is chosen on equal terms
    checkpoint_freq: int = 200_000  # env steps between resumable checkpoints (a DQN one holds its ~50 MB buffer)
    shaping_weight: float = 10.0  # potential-based shaping w (0 = none); shaping_gamma := the agent's gamma.
    # w = 10 pays ~+9 per 10 mm of progress, enough against the -401 failure to be learned; w = 1-3
    # taught both agents only to avoid failing (they timed out instead)
    shaping_target: str = "object"  # the robot's term of the potential (pushenv.world.SHAPING_TARGETS):
    # "object", its gap to the object; "prepush", its distance to the pre-push point behind the object
    train_episode_steps: int = 400  # TimeLimit of the training envs [steps]: the registered limit, so the
    # training episodes end where the evaluation's do
    failure_cost: float = 400.0  # of the training envs [steps]: the env's own. With bootstrap_time_limit
    # False and gamma 0.999 a failure (-401) is worth less than going on to the limit (at worst
    # -(1 - 0.999**400) / 0.001 = -329.8): the invariant of failure_margin, by 71.2 steps. With a 200-step
    # limit bootstrapped instead, going on for ever is worth -1000 and -401 looked better: one PPO seed
    # of five on random learned only to leave the workspace (docs/agents.md)
    bootstrap_time_limit: bool = False  # False: the training step limit ends an episode as a terminal state
    # (agents.vec_wrappers.TerminalTimeLimit, the shaping's potential 0 there as at any end). True: SB3
    # bootstraps the value at the limit (a limit that is not the task's end), and then the invariant
    # needs failure_cost > gamma / (1 - gamma)
    reward_scale: float = 0.1  # training rewards x this (a positive constant keeps the optimal policy;
    # -401 failures at scale 1 give value targets in the hundreds, which slows the value nets)
    output_dir: str = "runs/ppo-paper"
    vec_env: str = "native"  # "native" (pushenv.sb3_vec: one vectorized env, no N Python envs) or
    # "dummy" (SB3's DummyVecEnv of single envs: the same episodes, slower)
    noise_scales: tuple[float, float] | None = None  # (low, high): each training and evaluation episode
    # runs at a noise level drawn uniformly in [low, high] x the scenario's (native only). None: the
    # recipe's, RECIPE_NOISE_SCALES on a noisy scenario with the native env, else the scenario's own
    near_wall_fraction: float = 0.0  # share of the training episodes that start with the object near a
    # wall (pushenv_agents.vec_wrappers.NearWallStarts; native only); 0: the scenario's starts, ~3 % of
    # them near a wall on random. The evaluation episodes keep the scenario's starts
    near_wall_after: int = 0  # env steps of training before that share starts (0: from the first
    # episode); before it every training episode has the scenario's start. A quarter of the episodes
    # near a wall from the start slowed the early learning of some seeds (docs/agents.md)
    algo_config: PPOConfig | DQNConfig | None = field(default=None)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"TrainConfig.algo must be one of {ALGOS}, got {self.algo!r}")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"TrainConfig.scenario must be one of {sorted(SCENARIOS)}, got {self.scenario!r}")
        if self.n_envs is None:
            object.__setattr__(self, "n_envs", RECIPE_N_ENVS[self.algo])
        if self.n_eval_episodes is None:
            object.__setattr__(self, "n_eval_episodes", RECIPE_EVAL_EPISODES[self.algo])
        if self.total_timesteps is None:
            object.__setattr__(self, "total_timesteps", RECIPE_TIMESTEPS[self.algo, self.scenario])
        noisy = SCENARIOS[self.scenario].noise.enabled
        if self.noise_scales is None and noisy and self.vec_env == "native":
            object.__setattr__(self, "noise_scales", RECIPE_NOISE_SCALES)
        _check_positive_int(
            self, "total_timesteps", "n_envs", "eval_freq", "n_eval_episodes", "checkpoint_freq", "train_episode_steps"
        )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ValueError(
                f"TrainConfig.seed must be an integer 0..{MAX_SEED} (what SB3 seeds numpy with), got {self.seed!r}"
            )
        _check_range(self, "shaping_weight", 0.0, 100.0)
        if self.shaping_target not in SHAPING_TARGETS:
            target = self.shaping_target
            raise ValueError(f"TrainConfig.shaping_target must be one of {SHAPING_TARGETS}, got {target!r}")
        _check_range(self, "reward_scale", 0.0, 100.0, low_open=True)
        _check_range(self, "failure_cost", 0.0, 1e9)
        if not isinstance(self.bootstrap_time_limit, bool):
            value = self.bootstrap_time_limit
            raise ValueError(f"TrainConfig.bootstrap_time_limit must be True or False, got {value!r}")
        if not isinstance(self.output_dir, str) or not self.output_dir:
            raise ValueError(f"TrainConfig.output_dir must be a non-empty path, got {self.output_dir!r}")
        if self.vec_env not in ("dummy", "native"):
            raise ValueError(f"TrainConfig.vec_env must be 'dummy' or 'native', got {self.vec_env!r}")
        if self.noise_scales is not None:
            scales = self.noise_scales
            ok = isinstance(scales, tuple) and len(scales) == 2
            ok = ok and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in scales
            )
            if not (ok and 0 <= scales[0] <= scales[1]):
                raise ValueError(f"TrainConfig.noise_scales must be (low, high) with 0 <= low <= high, got {scales!r}")
            if self.vec_env != "native":
                raise ValueError("TrainConfig.noise_scales needs vec_env='native' (the noise level is set per sub-env)")
            if not SCENARIOS[self.scenario].noise.enabled:
                raise ValueError(f"TrainConfig.noise_scales: scenario {self.scenario!r} has no noise to scale")
        _check_range(self, "near_wall_fraction", 0.0, 1.0)
        if self.near_wall_fraction and self.scenario not in NEAR_WALL_SCENARIOS:
            raise ValueError(
                f"TrainConfig.near_wall_fraction needs a scenario that draws the whole start, one of "
                f"{NEAR_WALL_SCENARIOS}, not {self.scenario!r}"
            )
        if self.near_wall_fraction and self.vec_env != "native":
            raise ValueError("TrainConfig.near_wall_fraction needs vec_env='native' (it restarts sub-envs one by one)")
        after = self.near_wall_after
        if isinstance(after, bool) or not isinstance(after, int) or after < 0:
            raise ValueError(f"TrainConfig.near_wall_after must be an integer >= 0 [env steps], got {after!r}")
        if after and not self.near_wall_fraction:
            raise ValueError("TrainConfig.near_wall_after needs a near_wall_fraction above 0 (the share it starts)")
        expected = ALGO_CONFIGS[self.algo]
        if self.algo_config is None:
            object.__setattr__(self, "algo_config", expected())
        elif not isinstance(self.algo_config, expected):
            raise ValueError(
                f"TrainConfig.algo_config must be a {expected.__name__} for algo={self.algo!r}, "
                f"got {type(self.algo_config).__name__}"
            )

        horizon = None if self.bootstrap_time_limit else self.train_episode_steps
        try:  # any failure worth less than any episode that goes on, for the discount used
            check_failure_invariant(self.hyper.gamma, self.failure_cost, horizon)
        except ValueError as exc:
            raise ValueError(f"TrainConfig.failure_cost: {exc}") from None

    @property
    def num_envs(self) -> int:
        """The number of training envs (never None after construction)."""
        assert self.n_envs is not None
        return self.n_envs

    @property
    def eval_episodes(self) -> int:
        """The episodes of each evaluation (never None after construction)."""
        assert self.n_eval_episodes is not None
        return self.n_eval_episodes

    @property
    def hyper(self) -> PPOConfig | DQNConfig:
        """The algorithm's configuration (never None after construction)."""
        assert self.algo_config is not None
        return self.algo_config


def check_ppo_rollout(config: TrainConfig) -> None:
    """ValueError, naming the fix, if PPO's rollout (``n_steps`` x ``n_envs``) is no multiple of
    its ``batch_size``: SB3 would warn and train on a short mini-batch every epoch. For a new run
    or a new sweep trial only; a saved run resumes as it was started."""
    hyper = config.hyper
    if isinstance(hyper, PPOConfig) and (hyper.n_steps * config.num_envs) % hyper.batch_size:
        rollout = hyper.n_steps * config.num_envs
        fits = hyper.batch_size // math.gcd(hyper.batch_size, hyper.n_steps)  # the n_envs whose rollout it divides
        raise ValueError(
            f"PPO's rollout of n_steps {hyper.n_steps} x n_envs {config.num_envs} = {rollout} steps is no multiple "
            f"of its batch_size {hyper.batch_size}; give n_envs a multiple of {fits} (--n-envs), or a batch_size "
            f"that divides {rollout} (--hp batch_size=...)"
        )


def config_to_dict(config: TrainConfig) -> dict[str, Any]:
    """The resolved configuration as JSON-ready data (tuples become lists)."""
    data = dataclasses.asdict(config)
    data["algo_config"] = dataclasses.asdict(config.hyper)
    data["algo_config"]["net_arch"] = list(config.hyper.net_arch)
    return data


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Inverse of ``config_to_dict`` (for resuming a run); ValueError on unknown fields.

    A partial ``algo_config`` (a sweep trial's overrides) takes the dataclass defaults for the
    fields it leaves out. A full PPO dump (every other PPOConfig field) that lacks ``activation``
    describes a run with SB3's default tanh hidden layers, so it gets ``activation="tanh"``
    (one that lacks ``lr_schedule`` as well: those runs came before it, at a constant rate).
    """
    data = dict(data)
    algo_data = dict(data.pop("algo_config", None) or {})
    algo = data.get("algo", "ppo")
    cls = ALGO_CONFIGS.get(algo, PPOConfig)  # an unknown algo is refused by TrainConfig
    if "net_arch" in algo_data:
        algo_data["net_arch"] = tuple(algo_data["net_arch"])
    if algo == "ppo" and "activation" not in algo_data:
        other_fields = {f.name for f in dataclasses.fields(PPOConfig)} - {"activation", "lr_schedule"}
        if other_fields <= set(algo_data):
            algo_data["activation"] = "tanh"
    if isinstance(data.get("noise_scales"), list):
        data["noise_scales"] = tuple(data["noise_scales"])
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown TrainConfig field(s) {unknown}")
    try:
        return TrainConfig(**data, algo_config=cls(**algo_data))
    except TypeError as exc:
        raise ValueError(f"bad {cls.__name__} fields: {exc}") from None
