"""Presets and validated configuration.

A configuration is a tree of frozen dataclasses (:class:`StudyConfig`). Presets are TOML
files shipped in ``bocurriculum/presets``; a user TOML file overrides any field. Unknown keys,
wrong types and out-of-range values raise :class:`~bocurriculum.errors.ConfigError` naming the
key, the rule and the value, before any training starts.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from bocurriculum.curriculum.spaces import SPACES, search_space
from bocurriculum.errors import ConfigError
from bocurriculum.schemes import DEFAULT_SCHEMES, SCHEME_NAMES, SCHEMES

PRESETS = ("smoke", "quick", "benchmark", "gate", "harder-search", "pixels", "paper")


# The seed layout that the bounds below protect (bocurriculum.seeds documents it).
from bocurriculum.seeds import (
    FINAL_EVAL_OFFSET,
    MAX_TRAINING_SEED,
    TRACK_SEED_STRIDE,
)
from bocurriculum.seeds import SPLIT_SIZE as SPLIT_EPISODES


def _at_most(name: str, value, maximum, why: str):
    if value > maximum:
        raise ConfigError(f"{name} must be <= {maximum:,} ({why}); got {value!r}")


def _positive(name: str, value, minimum=1):
    if value < minimum:
        raise ConfigError(f"{name} must be >= {minimum}; got {value!r}")


def _choice(name: str, value, choices):
    if value not in choices:
        raise ConfigError(f"{name} must be one of {list(choices)}; got {value!r}")


@dataclass(frozen=True)
class EnvConfig:
    """Environment arguments shared by training and evaluation."""

    family: str = "carracing"
    """The env family: a built-in name (``carracing``, ``lunar-lander``) or ``module:ATTR``,
    an :class:`bocurriculum.families.EnvFamily` in an importable module."""
    obs_type: str = "state"
    """``"pixels"`` (96x96 RGB, CNN policy) or ``"state"`` (float vector, MLP policy)."""
    frame_skip: int = 2
    """Action repeat (physics steps per agent step)."""
    max_steps: int = 1000
    """Episode time limit in physics steps (1000 = 20 s)."""
    options: dict[str, Any] = field(default_factory=dict)
    """The env family's own options (``[env.options]``), each one the family declares
    (``EnvFamily.options``, with its default), e.g. CarRacing's ``solid_obstacles``."""

    def __post_init__(self):
        _choice("env.obs_type", self.obs_type, ("pixels", "state"))
        _positive("env.frame_skip", self.frame_skip)
        _positive("env.max_steps", self.max_steps)
        object.__setattr__(self, "options", dict(self.options))

    def kwargs(self) -> dict[str, Any]:
        """The constructor arguments this section gives the family's env."""
        return self.family_obj.kwargs(self)

    @property
    def family_obj(self):
        from bocurriculum.families import get_family

        return get_family(self.family)


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (Stable-Baselines3 names)."""

    n_steps: int = 1000
    """Agent steps per environment per rollout."""
    batch_size: int = 1000
    n_epochs: int = 10
    learning_rate: float = 5e-4
    """Learning rate of PPO-Default (fixed environment)."""
    curriculum_learning_rate: float = 0.0
    """Learning rate of curriculum runs; 0 takes the setting's (paper: 2e-4 for 'both')."""
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the MLP policy and value nets (state observations)."""
    log_std_init: float = 0.0

    def __post_init__(self):
        _positive("ppo.n_steps", self.n_steps, 2)
        _positive("ppo.batch_size", self.batch_size, 2)
        _positive("ppo.n_epochs", self.n_epochs)
        if not 0 < self.learning_rate < 1:
            raise ConfigError(f"ppo.learning_rate must be in (0, 1); got {self.learning_rate!r}")
        if not 0 <= self.curriculum_learning_rate < 1:
            raise ConfigError(
                f"ppo.curriculum_learning_rate must be in [0, 1); got "
                f"{self.curriculum_learning_rate!r}"
            )
        for name in ("gamma", "gae_lambda"):
            if not 0 < getattr(self, name) <= 1:
                raise ConfigError(f"ppo.{name} must be in (0, 1]; got {getattr(self, name)!r}")
        if not 0 < self.clip_range < 1:
            raise ConfigError(f"ppo.clip_range must be in (0, 1); got {self.clip_range!r}")
        if any(h < 1 for h in self.net_arch):
            raise ConfigError(f"ppo.net_arch must be positive layer sizes; got {self.net_arch}")


@dataclass(frozen=True)
class TrainConfig:
    """Budget and bookkeeping of one training run."""

    episodes: int = 1000
    """Nominal budget in episodes: timesteps = episodes * max_steps / frame_skip."""
    n_envs: int = 1
    """Parallel environments, stepped in one process (exact curriculum switching)."""
    seed: int = 0
    unit: str = "episodes"
    """What a curriculum's changepoints count while training: ``episodes`` (the paper's) or
    ``timesteps``: a changepoint at nominal episode ``t`` then switches at timestep
    ``t * env.max_steps / env.frame_skip``, so that each stage keeps its share of the run's
    timesteps, for families whose episodes vary in length (counting their episodes, the
    stages switch early or late). Search spaces and reports keep nominal episodes."""
    eval_every: int = 50
    """Validation evaluation every this many training episodes."""
    eval_episodes: int = 10
    """Validation episodes (hard set, validation seeds) per evaluation."""
    checkpoint_every: int = 50
    """Checkpoint (model, optimiser, curriculum position) every this many episodes."""
    share_prefixes: bool = True
    """A study's runs of one seed start from each other's checkpoints where they trained
    identically so far (the same first stage: bocurriculum.training.prefixes); the numbers
    are the same either way, only the compute differs. Not part of a study's identity."""
    torch_threads: int = 1
    device: str = "cpu"
    callbacks: tuple[str, ...] = ()
    """Your Stable-Baselines3 callback classes, ``"package.module:Class"`` or
    ``"path/to/file.py:Class"``, in every training run of the study (each run its own
    instance, made with no arguments: bocurriculum.training.callbacks; the trackers of
    bocurriculum.training.tracking, say). Not part of a study's identity."""
    numerics: str = "portable"
    """``portable``: CPU code paths pinned so that any x86-64 CPU with AVX2 computes the same
    numbers (bocurriculum.numerics); ``native``: each library picks its fastest path for this
    CPU, and the numbers may differ between CPU models."""

    def __post_init__(self):
        _positive("train.episodes", self.episodes, 2)
        _positive("train.n_envs", self.n_envs)
        _choice("train.unit", self.unit, ("episodes", "timesteps"))
        _at_most("train.n_envs", self.n_envs, TRACK_SEED_STRIDE,
                 "each training seed owns that many track seeds; more envs would share tracks "
                 "with the next seed")
        if not 0 <= self.seed < MAX_TRAINING_SEED:  # training tracks below the evaluation's
            raise ConfigError(f"train.seed must be in [0, {MAX_TRAINING_SEED}); got "
                              f"{self.seed!r}")
        _positive("train.eval_every", self.eval_every)
        _positive("train.eval_episodes", self.eval_episodes)
        _at_most("train.eval_episodes", self.eval_episodes, FINAL_EVAL_OFFSET,
                 "more would reach the validation episodes kept for search.final_eval_episodes")
        _positive("train.checkpoint_every", self.checkpoint_every)
        _positive("train.torch_threads", self.torch_threads)
        for i, spec in enumerate(self.callbacks):
            if ":" not in spec or not spec.rpartition(":")[2]:
                raise ConfigError(f"train.callbacks[{i}] must be 'package.module:Class' or "
                                  f"'path/to/file.py:Class'; got {spec!r}")
        _choice("train.numerics", self.numerics, ("portable", "native"))
        if self.numerics == "portable" and self.torch_threads != 1:
            raise ConfigError(
                f"train.torch_threads must be 1 with train.numerics = 'portable' (more threads "
                f"split torch's reductions by the machine's cores); got {self.torch_threads!r}: "
                "set train.numerics = 'native' to use more threads")


@dataclass(frozen=True)
class SearchConfig:
    """The BO curriculum search, its noise model and the confirmation of its pick."""

    n_warmup: int = 5
    n_trials: int = 14
    objective: str = "max_last"
    """What one training run scores: ``max_last`` (max of the last ``objective_k`` periodic
    validations, the authors'), ``mean_last`` (their mean) or ``final_eval`` (model
    ``eval.model`` on ``final_eval_episodes`` fresh validation episodes: the model that is
    scored is the model that is tested). A trial's value is the mean over its seeds."""
    objective_k: int = 3
    final_eval_episodes: int = 50
    seeds: int = 1
    """Training seeds per trial (k); the trial's value is their mean, its noise variance the
    pooled within-trial variance divided by k."""
    noise_seeds: int = 3
    """With ``seeds = 1``: seeds of the first warm-up trial, the replicated point that
    measures the noise (>= 2)."""
    batch: int = 1
    """BO trials planned without each other's results: trial n is asked from the trials
    <= n - batch, the rest pending. Part of the result (unlike ``parallel``); <= n_warmup."""
    ucb_lambda: float | None = None
    """UCB weight on the posterior std; 0 is pure exploitation; unset takes the setting's
    (1.9 for 'both')."""
    prior_mean: str = "mean"
    """GP prior mean: ``mean`` (of the observations) or ``zero`` (the paper's)."""
    fit_length_scales: bool = False
    space: str = "changepoints"
    """What the search searches: ``changepoints`` (the paper's box of changepoints around the
    manual curriculum) or ``fractions`` (every schedule of the setting's stages: each stage's
    share of the budget, any share 0; it contains PPO-Default, hard-only, the manual
    curriculum and the paper's box)."""
    seed_model: bool = True
    """The GP is told each seed's value with its seed label and models a per-seed offset
    shared by all curricula (the common random numbers of the design), measuring the noise
    net of it; ``false`` tells trial means (the paper's model)."""
    confirm_top: int = 3
    """Candidates (top by GP posterior mean) retrained with fresh seeds; 0 skips the
    confirmation and takes the GP's recommendation."""
    confirm_spacing: float = 1.0
    """Confirmation candidates are distinct: one within this many length scales of a better
    ranked candidate in every coordinate is skipped (0: only exact repeats are)."""
    confirm_seeds: int = 2
    """Fresh training seeds of each confirmation candidate."""
    race_seeds: int = 0
    """> ``confirm_seeds``: the confirmation races the candidates against ``incumbent`` on
    common fresh seeds, in rounds from ``confirm_seeds`` doubling up to this, dropping a
    candidate once it is resolved worse (bocurriculum.study.race); 0: no race."""
    incumbent: str = "manual"
    """The scheme the race compares the candidates with (``manual``, ``default`` or ``hard``:
    a point of the search space)."""
    parallel: int = 1
    """Training runs in flight at once (cores or Ray workers); never changes the result."""
    executor: str = "local"
    ray_address: str = ""
    max_retries: int = 2

    def __post_init__(self):
        _positive("search.n_warmup", self.n_warmup, 1)
        _positive("search.n_trials", self.n_trials, 0)
        if self.objective == "mean_seeds":
            raise ConfigError(
                "search.objective 'mean_seeds' was removed: every objective is now averaged "
                "over search.seeds training seeds; use objective = 'max_last' with seeds = k"
            )
        _choice("search.objective", self.objective, ("max_last", "mean_last", "final_eval"))
        _positive("search.objective_k", self.objective_k)
        _positive("search.final_eval_episodes", self.final_eval_episodes)
        _at_most("search.final_eval_episodes", self.final_eval_episodes,
                 SPLIT_EPISODES - FINAL_EVAL_OFFSET, "the validation split has no more seeds")
        _positive("search.seeds", self.seeds)
        _positive("search.noise_seeds", self.noise_seeds, 2)
        _positive("search.batch", self.batch)
        if self.batch > self.n_warmup:
            raise ConfigError(
                f"search.batch must be <= search.n_warmup ({self.n_warmup}): the first BO trial "
                f"needs a told warm-up trial; got {self.batch}"
            )
        if self.ucb_lambda is not None and not (0 <= self.ucb_lambda < float("inf")):
            raise ConfigError(
                f"search.ucb_lambda must be a finite number >= 0 (0: pure exploitation); got "
                f"{self.ucb_lambda!r}"
            )
        _choice("search.prior_mean", self.prior_mean, ("mean", "zero"))
        _choice("search.space", self.space, tuple(SPACES))
        _positive("search.confirm_top", self.confirm_top, 0)
        if isinstance(self.confirm_spacing, bool) or not isinstance(
                self.confirm_spacing, (int, float)) or not 0 <= self.confirm_spacing < 1e6:
            raise ConfigError(
                f"search.confirm_spacing must be a number >= 0 (length scales; 0 keeps "
                f"every distinct point); got {self.confirm_spacing!r}")
        _positive("search.confirm_seeds", self.confirm_seeds)
        _positive("search.race_seeds", self.race_seeds, 0)
        _choice("search.incumbent", self.incumbent,
                tuple(dict.fromkeys(n for sp in SPACES.values() for n in sp.incumbents)))
        if 0 < self.race_seeds <= self.confirm_seeds:
            raise ConfigError(f"search.race_seeds ({self.race_seeds}) must be 0 (no race) or "
                              f"more than search.confirm_seeds ({self.confirm_seeds})")
        if self.race_seeds and self.confirm_seeds < 2:
            raise ConfigError("search.race_seeds: a race's rounds start with "
                              f"search.confirm_seeds >= 2; got {self.confirm_seeds}")
        if self.race_seeds and self.confirm_top < 1:
            raise ConfigError("search.race_seeds races the confirmation's candidates: set "
                              "search.confirm_top >= 1")
        holds = SPACES[self.space].incumbents
        if self.race_seeds and self.incumbent not in holds:
            others = [n for n, sp in SPACES.items() if self.incumbent in sp.incumbents]
            raise ConfigError(f"search.incumbent {self.incumbent!r} is not a point of the "
                              f"{self.space} space (it holds {list(holds)}); use "
                              f"search.space = {others[0]!r} or an incumbent of {list(holds)}")
        _positive("search.parallel", self.parallel)
        _choice("search.executor", self.executor, ("local", "ray"))
        _positive("search.max_retries", self.max_retries, 0)


@dataclass(frozen=True)
class EvalConfig:
    """The final evaluation."""

    test_episodes: int = 500
    bucket_episodes: int = 100
    workers: int = 1
    """Processes each agent's test spreads its episodes over, inside its executor slot (the
    study tests ``search.parallel`` agents at once, beside its last training runs)."""
    batch_size: int = 16
    policy_mode: str = "mean"
    """``mean`` (expected clipped action: acts as the agent was trained), ``mode`` (SB3's
    deterministic action) or ``stochastic`` (seeded samples)."""
    compare_stochastic: bool = True
    """Also evaluate the stochastic policy on the hard set and report both."""
    video: bool = True
    """A GIF of the BO agent on a hard test track at the end of the study
    (``eval/bo_hard.gif``). The study probes the env's rendering before any work; an env
    that cannot render (no ``render_mode="rgb_array"``, no RGB frame) skips it with a
    one-line note, and ``false`` turns it off."""
    seeds: int = 5
    """Fresh training seeds of every scheme in the final comparison (none used in the
    search); each is tested on the same paired test episodes."""
    model: str = "final"
    """The model that is scored (``final_eval`` objective) and tested: ``final``
    (``model_final.zip``) or ``best`` (best on periodic validation)."""

    def __post_init__(self):
        _positive("eval.seeds", self.seeds)
        _choice("eval.model", self.model, ("final", "best"))
        _positive("eval.test_episodes", self.test_episodes)
        _positive("eval.bucket_episodes", self.bucket_episodes)
        _positive("eval.workers", self.workers)
        _positive("eval.batch_size", self.batch_size)
        _choice("eval.policy_mode", self.policy_mode, ("mean", "mode", "stochastic"))


# The schemes, their labels and styles: bocurriculum.schemes (the registry, declared once).
SCHEME_LABELS = {name: spec.label for name, spec in SCHEMES.items()}


@dataclass(frozen=True)
class Score:
    """What scores a run (``study.score``, ``study.score_direction``): the return or a
    metric's summary column, and whether higher or lower is better.

    :attr:`key` is its column in an evaluation summary and in ``evaluations.csv``
    (``return_mean`` for the return); :meth:`oriented` turns a value into what the search
    maximises."""

    name: str = "return"
    direction: str = "maximize"

    @classmethod
    def of(cls, name: str | None = None, direction: str | None = None) -> Score:
        return cls(name or "return", direction or "maximize")

    @classmethod
    def from_config(cls, config: Mapping[str, Any] | None) -> Score:
        """The score of a stored config (``StudyConfig.to_dict()``; configs written before
        ``study.score`` scored the return)."""
        study = (config or {}).get("study") if isinstance(config, Mapping) else None
        study = study if isinstance(study, Mapping) else {}
        return cls.of(study.get("score"), study.get("score_direction"))

    @property
    def key(self) -> str:
        return "return_mean" if self.name == "return" else self.name

    @property
    def sign(self) -> float:
        return 1.0 if self.direction == "maximize" else -1.0

    def oriented(self, value: float) -> float:
        """``value`` as the search maximises it (negated when minimised)."""
        return self.sign * float(value)

    @property
    def better(self) -> str:
        """``"higher"`` or ``"lower"``: which way is better."""
        return "higher" if self.sign > 0 else "lower"

    @property
    def is_return(self) -> bool:
        return self.name == "return"


@dataclass(frozen=True)
class StudySection:
    """What the study compares (``[study]`` in a config file)."""

    schemes: tuple[str, ...] = DEFAULT_SCHEMES
    """The schemes trained and tested with the final seeds; stored in the report's order.
    Not part of a study's identity: adding schemes to a finished study reuses its work.
    Without ``bo`` no search runs: the study trains and tests the listed fixed schemes."""
    reference: str = ""
    """The scheme every other one is compared with in the report (empty: ``bo`` when it is
    searched, else the first scheme in report order). Not part of a study's identity."""
    primary: tuple[str, ...] = ()
    """The study's one primary comparison, ``(a, b)`` for ``a - b``, whose verdict is not
    adjusted for the others (empty: ``bo`` against ``manual`` when BO is searched and the
    manual curriculum compared, else the reference against the first other scheme in report
    order). Every other paired comparison of the report is Holm-adjusted over the family.
    Not part of a study's identity."""
    estimand: str = "median"
    """What a paired verdict is about: ``"median"`` (the median per-seed difference, a
    distribution-free interval that keeps its coverage when seeds collapse) or ``"mean"``
    (Student's t; under-covers for skewed differences). bocurriculum.stats. Not part of a
    study's identity."""
    max_seeds: int = 0
    """The cap of the final comparison's rounds: > ``eval.seeds`` adds paired seeds in rounds
    (``eval.seeds``, then doubling, then the cap) to every scheme until the primary
    comparison is resolved either way by the group-sequential rule
    (:mod:`bocurriculum.stats.sequential`) or the cap is reached; 0 (the default): one round of
    ``eval.seeds``. Not part of a study's identity (raising it on a finished study trains
    only the new rounds)."""
    spending: str = "obrien-fleming"
    """The rounds' alpha spending: ``"obrien-fleming"`` (little early, nearly the power of
    one test at the cap) or ``"pocock"`` (more early)."""
    detect: float = 0.0
    """Plan the final seeds for this paired difference (objective units): > 0 sets
    ``eval.seeds`` to the fewest seeds that resolve it at 80% power, for per-seed
    differences of sd ``detect_sd`` (bocurriculum.stats.seeds_to_detect); 0 keeps
    ``eval.seeds``."""
    detect_sd: float = 100.0
    """The sd of one seed's paired difference that ``detect`` plans for (the default is
    between the spreads measured at the quick budget and at the gate's; docs/results.md)."""
    score: str = "return"
    """What scores a run: ``"return"`` (the mean episode return) or the summary column of
    one of the env family's metrics (``Metric.summary_name``, e.g. ``"success_rate"``). The
    search optimises it (``search.objective`` says over which validations), ``model_best``
    is the validation best by it, and the final comparison ranks and compares the schemes
    by it on the test episodes. Part of a study's identity."""
    score_direction: str = "maximize"
    """``"maximize"`` or ``"minimize"`` :attr:`score`. The search always maximises its
    objective: the score, negated when minimised."""

    def __post_init__(self):
        if not isinstance(self.score, str) or not self.score:
            raise ConfigError(f"study.score must be 'return' or the summary name of one of "
                              f"the env family's metrics; got {self.score!r}")
        _choice("study.score_direction", self.score_direction, ("maximize", "minimize"))
        for name in ("detect", "detect_sd"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    0 <= value < float("inf")):
                raise ConfigError(f"study.{name} must be a finite number >= 0; got {value!r}")
        if self.detect > 0 and self.detect_sd <= 0:
            raise ConfigError(f"study.detect_sd must be > 0 to plan for study.detect = "
                              f"{self.detect!r}; got {self.detect_sd!r}")
        schemes = tuple(self.schemes)
        if not schemes:
            raise ConfigError(f"study.schemes must name at least one of {list(SCHEME_NAMES)}")
        for name in schemes:
            if name not in SCHEME_NAMES:
                raise ConfigError(
                    f"study.schemes: unknown scheme {name!r}; choose from {list(SCHEME_NAMES)}")
        if len(set(schemes)) != len(schemes):
            raise ConfigError(f"study.schemes names a scheme twice; got {list(schemes)}")
        if "random" in schemes and "bo" not in schemes:
            raise ConfigError("study.schemes: 'random' shares the warm-up and the journal of "
                              "'bo'; add 'bo' to the schemes")
        object.__setattr__(self, "schemes",
                           tuple(n for n in SCHEME_NAMES if n in schemes))
        if self.reference and self.reference not in self.schemes:
            raise ConfigError(f"study.reference must be one of study.schemes "
                              f"{list(self.schemes)}; got {self.reference!r}")
        _choice("study.estimand", self.estimand, ("median", "mean"))
        _choice("study.spending", self.spending, ("obrien-fleming", "pocock"))
        if isinstance(self.max_seeds, bool) or not isinstance(self.max_seeds, int) or \
                self.max_seeds < 0:
            raise ConfigError(f"study.max_seeds must be an integer >= 0 (0: no rounds); got "
                              f"{self.max_seeds!r}")
        primary = tuple(self.primary)
        if primary:
            if len(primary) != 2 or primary[0] == primary[1]:
                raise ConfigError(f"study.primary must name two different schemes (a, b) "
                                  f"for a - b, e.g. ['bo', 'manual']; got {list(primary)}")
            for name in primary:
                if name not in self.schemes:
                    raise ConfigError(f"study.primary: {name!r} is not one of study.schemes "
                                      f"{list(self.schemes)}")
        object.__setattr__(self, "primary", primary)

    @property
    def compared_with(self) -> str:
        """The reference scheme of the report (``reference``, else ``bo`` if searched, else
        the first scheme)."""
        if self.reference:
            return self.reference
        return "bo" if "bo" in self.schemes else self.schemes[0]

    def primary_comparison(self, reference: str | None = None) -> tuple[str, str] | None:
        """The primary comparison ``(a, b)`` (``primary``, else ``bo`` - ``manual`` when both
        are compared, else the reference against the first other scheme); None with one
        scheme."""
        if self.primary:
            return (self.primary[0], self.primary[1])
        if "bo" in self.schemes and "manual" in self.schemes:
            return ("bo", "manual")
        ref = reference or self.compared_with
        others = [n for n in self.schemes if n != ref]
        return (ref, others[0]) if others else None


@dataclass(frozen=True)
class SeedPlan:
    """Training seeds by role; disjoint, and all below 100 (so below the evaluation seeds)."""

    search: tuple[int, ...]
    """Seeds of every search trial."""
    first: tuple[int, ...]
    """Seeds of the first warm-up trial (more than ``search`` when that has one seed)."""
    confirm: tuple[int, ...]
    """Fresh seeds of the confirmation candidates (with a race: every round's, in order)."""
    final: tuple[int, ...]
    """Fresh seeds of every scheme of the final comparison (its first round)."""
    reserve: tuple[int, ...] = ()
    """The final comparison's seeds up to ``study.max_seeds`` (``final`` its first ones):
    the rounds take them in this order."""


@dataclass(frozen=True)
class StudyConfig:
    """Everything one study (or one of its parts) needs."""

    preset: str = "quick"
    setting: str = ""
    """The curriculum setting of the env family; empty takes the family's default (CarRacing:
    ``both``)."""
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    study: StudySection = field(default_factory=StudySection)

    def __post_init__(self):
        family = self.family
        if not self.setting:
            object.__setattr__(self, "setting",
                               family.default_setting or next(iter(family.settings)))
        _choice("setting", self.setting, sorted(family.settings))
        _choice("env.obs_type", self.env.obs_type, family.obs_types)
        family.score_metric(self.study.score)  # a name the family summarizes, or an error
        family.check_options(self.env.options)
        # an option at its family's default is left out: one identity whether written or not
        kept = {k: v for k, v in self.env.options.items() if v != family.options[k]}
        if kept != self.env.options:
            object.__setattr__(self, "env", dataclasses.replace(self.env, options=kept))
        if "paper-bo" in self.study.schemes and family.settings[self.setting].paper_bo is None:
            with_bo = sorted(n for n, st in family.settings.items() if st.paper_bo is not None)
            raise ConfigError(
                f"study.schemes: 'paper-bo' needs a published BO curriculum, and setting "
                f"{self.setting!r} has none (settings with one: {', '.join(with_bo) or 'none'}"
                "); drop paper-bo from the schemes")
        if self.study.detect > 0:
            from bocurriculum.stats import seeds_to_detect

            try:
                n = seeds_to_detect(self.study.detect, self.study.detect_sd,
                                    estimand=self.study.estimand)
            except ValueError as err:
                raise ConfigError(f"study.detect = {self.study.detect!r}: {err}") from None
            object.__setattr__(self, "eval", dataclasses.replace(self.eval, seeds=n))
        plan = self.seed_plan()
        if 0 < self.study.max_seeds < self.eval.seeds:
            raise ConfigError(f"study.max_seeds ({self.study.max_seeds}) must be 0 or at least "
                              f"eval.seeds ({self.eval.seeds}): it caps the rounds that start "
                              "with eval.seeds")
        if self.study.max_seeds > self.eval.seeds and self.eval.seeds < 2:
            raise ConfigError("study.max_seeds: rounds need eval.seeds >= 2")
        if plan.reserve[-1] >= MAX_TRAINING_SEED:
            raise ConfigError(
                f"training seeds must stay below {MAX_TRAINING_SEED} (training tracks stay "
                "below the "
                f"evaluation seeds); train.seed = {self.train.seed} plus the search's "
                f"{len(plan.first)} (search.seeds = {self.search.seeds}, search.noise_seeds = "
                f"{self.search.noise_seeds}), search.confirm_seeds = "
                f"{self.search.confirm_seeds} and eval.seeds = {self.eval.seeds} (study."
                f"max_seeds = {self.study.max_seeds}) reach {plan.reserve[-1]}: use fewer "
                "seeds or a smaller train.seed"
            )

    @property
    def family(self):
        """The env family (:class:`bocurriculum.families.EnvFamily`) of ``env.family``."""
        return self.env.family_obj

    @property
    def score(self) -> Score:
        """What scores a run (``study.score`` and ``study.score_direction``)."""
        return Score.of(self.study.score, self.study.score_direction)

    @property
    def setting_obj(self):
        """The curriculum setting (:class:`bocurriculum.curriculum.Setting`) in use."""
        return self.family.setting(self.setting)

    @property
    def search_space(self):
        """The search space (:class:`bocurriculum.curriculum.SearchSpace`) of
        ``search.space``, for this setting and ``train.episodes``."""
        return search_space(self.search.space, self.setting_obj, self.train.episodes)

    def seed_plan(self) -> SeedPlan:
        """The disjoint training seeds of the search, the confirmation and the final
        comparison."""
        s, base = self.search, self.train.seed
        search = tuple(range(base, base + s.seeds))
        first = search if s.seeds > 1 else tuple(range(base, base + s.noise_seeds))
        nxt = base + len(first)
        confirm = tuple(range(nxt, nxt + max(s.confirm_seeds, s.race_seeds)))
        start = nxt + len(confirm)
        final = tuple(range(start, start + self.eval.seeds))
        reserve = tuple(range(start, start + max(self.eval.seeds, self.study.max_seeds)))
        return SeedPlan(search=search, first=first, confirm=confirm, final=final,
                        reserve=reserve)

    def race_rounds(self) -> tuple[int, ...]:
        """The seed counts of the confirmation race's rounds (``search.confirm_seeds`` alone
        without a race)."""
        from bocurriculum.stats import rounds_between

        s = self.search
        if s.race_seeds <= s.confirm_seeds:
            return (s.confirm_seeds,)
        return rounds_between(s.confirm_seeds, s.race_seeds)

    def final_rounds(self) -> tuple[int, ...]:
        """The seed counts of the final comparison's rounds: ``eval.seeds`` alone, or
        doubling from it to ``study.max_seeds``."""
        from bocurriculum.stats import rounds_between

        if self.study.max_seeds <= self.eval.seeds:
            return (self.eval.seeds,)
        return rounds_between(self.eval.seeds, self.study.max_seeds)

    @property
    def total_timesteps(self) -> int:
        """Agent timesteps of one training run."""
        return self.train.episodes * self.env.max_steps // self.env.frame_skip

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def identity(self) -> dict[str, Any]:
        """What this configuration's results depend on: :meth:`to_dict` minus the fields of
        :data:`NOT_RESULTS`, which change where and how fast work runs but not its results
        (executor, parallelism, workers, device, threads, which schemes the report
        compares). A run or study may be resumed with other values of these; a different
        identity is refused."""
        import json

        return strip_not_results(json.loads(json.dumps(self.to_dict())))

    def replace(self, **sections) -> StudyConfig:
        """A copy with some sections' fields replaced: ``cfg.replace(train={"seed": 1})``."""
        data = self.to_dict()
        for key, value in sections.items():
            if isinstance(value, dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return from_dict(data)


# ------------------------------------------------------------------------- building
def _coerce(path: str, value: Any, tp: Any) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if type(None) in args:  # X | None: None is the default, TOML cannot write it
        inner = next(a for a in args if a is not type(None))
        return None if value is None else _coerce(path, value, inner)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} must be true or false; got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path} must be an integer; got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path} must be a number; got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} must be a string; got {value!r}")
        return value
    if origin is dict:  # a table of scalars (a family's own options)
        if not isinstance(value, dict):
            raise ConfigError(f"{path} must be a table; got {value!r}")
        for key, item in value.items():
            if not isinstance(item, (bool, int, float, str)):
                raise ConfigError(f"{path}.{key} must be true/false, a number or a string; "
                                  f"got {item!r}")
        return dict(value)
    if origin is tuple:
        item = args[0] if args else int
        kind = "strings" if item is str else "integers"
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{path} must be a list of {kind}; got {value!r}")
        return tuple(_coerce(f"{path}[{i}]", v, item) for i, v in enumerate(value))
    raise TypeError(f"unsupported config type {tp} at {path}")  # pragma: no cover


def _build(cls, data: dict[str, Any], prefix: str = ""):
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'} must be a table; got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(
            f"unknown config key {prefix}{unknown[0]!r}; known keys{' of ' + prefix.rstrip('.') if prefix else ''}: "
            f"{sorted(names)}"
        )
    kwargs = {}
    for name, value in data.items():
        tp = hints[name]
        if dataclasses.is_dataclass(tp):
            kwargs[name] = _build(tp, value, f"{prefix}{name}.")
        else:
            kwargs[name] = _coerce(f"{prefix}{name}", value, tp)
    return cls(**kwargs)



#: ``(section, key)`` of the fields that are not part of a configuration's identity
#: (:meth:`StudyConfig.identity`).
NOT_RESULTS = (("search", "parallel"), ("search", "executor"), ("search", "ray_address"),
               ("eval", "workers"), ("eval", "batch_size"), ("train", "device"),
               ("train", "torch_threads"), ("train", "share_prefixes"), ("train", "callbacks"), ("study", "schemes"), ("study", "reference"),
               ("study", "primary"), ("study", "estimand"), ("study", "max_seeds"),
               ("study", "spending"), ("study", "detect"), ("study", "detect_sd"))


def strip_not_results(data: dict) -> dict:
    """``data`` (a config as plain dicts) without the fields of :data:`NOT_RESULTS`."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for section, key in NOT_RESULTS:
        data.get(section, {}).pop(key, None)
    env = data.get("env")
    if isinstance(env, dict):
        env = data["env"] = migrate_env(env)
        if not env.get("options"):
            env.pop("options", None)  # none set: as configs written before env.options
    if isinstance(env, dict) and env.get("family") == "carracing":
        del env["family"]  # the default family: as configs written before families
    study = data.get("study")
    if isinstance(study, dict):  # the defaults: as configs written before study.score
        if study.get("score") == "return":
            del study["score"]
        if study.get("score_direction") == "maximize":
            del study["score_direction"]
    if data.get("study") == {}:  # only what to compare: as configs written before [study]
        del data["study"]
    train = data.get("train")
    if isinstance(train, dict) and train.get("unit") == "episodes":
        del train["unit"]  # the default: as configs written before train.unit
    return data

#: ``[env]`` keys that became a family's own options (``[env.options]``), by family.
MOVED_ENV_OPTIONS = {"solid_obstacles": "carracing"}


def migrate_env(env: dict) -> dict:
    """An ``[env]`` table as this version writes it, from one a version before
    ``env.options`` wrote (``solid_obstacles`` was a key of ``[env]``): a moved key that is
    not its default (false) goes into ``options``."""
    if not any(k in env for k in MOVED_ENV_OPTIONS):
        return env
    env = dict(env)
    options = dict(env.get("options") or {})
    for key in MOVED_ENV_OPTIONS:
        if key in env:
            value = env.pop(key)
            if value:
                options.setdefault(key, value)
    env["options"] = options
    return env


def from_dict(data: dict[str, Any]) -> StudyConfig:
    """Build and validate a :class:`StudyConfig` from nested dicts: a user's (checked) or
    a stored configuration (``StudyConfig.to_dict()`` of this or an older version,
    migrated: :func:`migrate_env`)."""
    if isinstance(data, dict) and isinstance(data.get("env"), dict):
        data = {**data, "env": migrate_env(data["env"])}
    return _build(StudyConfig, data)


def _merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for k, v in override.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) else v
    return out


def preset_text(name: str) -> str:
    """The TOML text of a shipped preset."""
    _choice("preset", name, PRESETS)
    return resources.files("bocurriculum.presets").joinpath(f"{name}.toml").read_text()


def preset_data(name: str) -> dict[str, Any]:
    """A shipped preset as nested dicts; a preset whose file starts with ``extends = "NAME"``
    is that preset with its own tables merged over it."""
    data = tomllib.loads(preset_text(name))
    base = data.pop("extends", None)
    if base is not None:
        if base == name:
            raise ConfigError(f"preset {name!r} extends itself")
        data = _merge(preset_data(base), data)
    return data


#: The presets a family gets from its declared ``ppo`` and ``budget`` without naming them:
#: their study design (seeds, trials, warm-up, confirmation, tests) with its PPO and budget.
FAMILY_PRESETS = ("quick", "benchmark", "gate")


def _family_preset(family, preset: str, data: dict, refuse: bool) -> dict:
    """The shipped preset ``data`` adapted to ``family`` (not CarRacing). For quick,
    benchmark and gate, where the family declares ``ppo`` and ``budget``: the preset's
    CarRacing parts give way (its ``setting``, for the family's default; its ``[ppo]``, for
    the family's ``ppo``; ``paper-bo``, where that setting has no published curriculum) and
    the family's ``budget`` is merged over its ``[env]`` and ``[train]``. Then the family's
    ``detect_sd`` (where declared) and its changes to the preset (``family.presets``). A
    preset that is neither derived nor named is refused where ``refuse``."""
    named = family.presets.get(preset)
    derived = preset in FAMILY_PRESETS and family.ppo is not None
    if named is None and not derived and refuse:
        adapts = sorted({*family.presets, *(FAMILY_PRESETS if family.ppo is not None else ())})
        declare = ("declare its EnvFamily's ppo (its [ppo] settings) and budget (env."
                   "max_steps, env.frame_skip, train.episodes), or name the preset in its "
                   "presets" if preset in FAMILY_PRESETS else "name the preset in its presets")
        raise ConfigError(
            f"preset {preset!r} is CarRacing's and family {family.name!r} does not adapt "
            f"it; its presets: {adapts or 'none'}: {declare} (or pass --config FILE with "
            "the whole configuration)")
    if derived:
        data = {k: v for k, v in data.items() if k not in ("setting", "ppo")}
        data["ppo"] = dict(family.ppo)
        for section, values in family.budget.items():
            data[section] = {**data.get(section, {}), **values}
        setting = (named or {}).get("setting") or family.default_setting or next(
            iter(family.settings))
        schemes = data.get("study", {}).get("schemes", ())
        if "paper-bo" in schemes and family.settings[setting].paper_bo is None:
            data["study"] = {**data["study"],
                             "schemes": [n for n in schemes if n != "paper-bo"]}
    if family.detect_sd is not None:
        data["study"] = {**data.get("study", {}), "detect_sd": float(family.detect_sd)}
    return _merge(data, named or {})


def load_config(
    preset: str = "quick",
    config_file: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> StudyConfig:
    """Resolve a preset, then a user TOML file, then explicit overrides (CLI flags).

    An env family other than CarRacing (``env.family`` in the file or the overrides) adapts
    the preset first (:func:`_family_preset`): its declared PPO settings and budget for
    quick, benchmark and gate, its measured ``detect_sd``, its own changes
    (``family.presets[preset]``); a preset the family does not adapt is refused, naming
    those it does and what to declare."""
    data = preset_data(preset)
    data["preset"] = preset
    user: dict[str, Any] = {}
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"--config file {str(path)!r} does not exist")
        try:
            user = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"--config file {str(path)!r} is not valid TOML: {err}") from err
    spec = next((d["env"]["family"] for d in (overrides or {}, user, data)
                 if isinstance(d.get("env"), dict) and "family" in d["env"]), None)
    if spec is not None and spec != "carracing":
        from bocurriculum.families import get_family

        data = _family_preset(get_family(spec), preset, data, refuse=not user)
    for source, given in (("--config file", user), ("overrides", overrides or {})):
        env = given.get("env") if isinstance(given, dict) else None
        for key, family in MOVED_ENV_OPTIONS.items():
            if isinstance(env, dict) and key in env:
                raise ConfigError(
                    f"env.{key} (in the {source}) is now an option of the {family} family: "
                    f"write it under [env.options] ({key} = {str(env[key]).lower()}), or "
                    f"--set env.options.{key}=...")
    data = _merge(data, user)
    if overrides:
        data = _merge(data, overrides)
    return from_dict(data)
