"""What a study will run and about how long it will take, from a short measurement (made
once per machine and configuration, then cached: :func:`cached_throughput`)."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from bocurriculum.config import StudyConfig
from bocurriculum.study.schemes import SCHEMES, default_curriculum


def _timer_callback():
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutTimer(BaseCallback):
        """Notes when the rollout ends, so that the update after it is timed apart."""

        rollout_end = 0.0

        def _on_rollout_end(self) -> None:
            self.rollout_end = time.perf_counter()

        def _on_step(self) -> bool:
            return True

    return RolloutTimer()


def _measure(cfg: StudyConfig, barrier=None) -> dict[str, float]:
    """One process's rates: a real PPO rollout and update of this configuration, then the
    trained policy stepping its envs (as validation and testing do). With ``barrier``, the
    timing starts once every process of the measurement is ready.

    The update runs one epoch, and its time counts ``ppo.n_epochs`` times: every epoch does
    the same work (the same minibatches, shuffled), so the one measured stands for all of
    them, and the paper preset's probe takes ~7 s instead of ~45 s (its 10 epochs of the CNN
    were 90% of the measurement)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from bocurriculum import numerics
    from bocurriculum.curriculum import CurriculumSchedule
    from bocurriculum.training.policy import unchecked_distributions
    from bocurriculum.training.run import make_env
    from bocurriculum.training.vec_env import LockstepVecEnv

    numerics.configure_torch(cfg.train.numerics, cfg.train.torch_threads)
    schedule = CurriculumSchedule(default_curriculum(cfg))
    venv = VecMonitor(LockstepVecEnv([lambda: make_env(cfg, schedule)] * cfg.train.n_envs))
    venv.seed(cfg.train.seed)
    policy = "CnnPolicy" if cfg.env.obs_type == "pixels" else "MlpPolicy"
    kwargs = {"net_arch": list(cfg.ppo.net_arch)} if policy == "MlpPolicy" else {}
    model = PPO(policy, venv, n_steps=cfg.ppo.n_steps, batch_size=cfg.ppo.batch_size,
                n_epochs=1, policy_kwargs=kwargs, seed=cfg.train.seed,
                device=cfg.train.device, verbose=0)
    n = cfg.ppo.n_steps * cfg.train.n_envs
    timer = _timer_callback()
    if barrier is not None:
        barrier.wait()
    with unchecked_distributions():  # as training and evaluation run
        t0 = time.perf_counter()
        model.learn(n, callback=timer)
        end = time.perf_counter()
        rollout = timer.rollout_end - t0
        train_s = (rollout + cfg.ppo.n_epochs * (end - timer.rollout_end)) / n
        obs = venv.reset()
        t0 = time.perf_counter()
        steps = 100
        for _ in range(steps):
            obs = venv.step(model.predict(obs, deterministic=True)[0])[0]
        eval_s = (time.perf_counter() - t0) / (steps * cfg.train.n_envs)
    venv.close()
    return {"train_s_per_step": train_s, "env_s_per_step": eval_s}


def _measure_in_process(config: dict, barrier, queue) -> None:
    from bocurriculum.config import from_dict

    queue.put(_measure(from_dict(config), barrier))


def measure_throughput(cfg: StudyConfig, processes: int = 1) -> dict[str, float]:
    """Seconds per agent timestep of training (rollout + update) and of the policy stepping
    its envs (validation and testing), measured with real PPO on this configuration.

    ``processes > 1`` measures that many at once, each in its own process (as the study runs
    its trainings), and returns their mean: on a machine whose cores share caches and memory
    bandwidth one process alone runs faster than each of several.

    This measures every time (a benchmark's use); the plan's estimate takes
    :func:`cached_throughput`'s.
    """
    if processes <= 1:
        return _measure(cfg)
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(processes), ctx.Queue()
    procs = [ctx.Process(target=_measure_in_process, args=(cfg.to_dict(), barrier, queue),
                         daemon=True) for _ in range(processes)]
    for proc in procs:
        proc.start()
    try:
        rates = [queue.get(timeout=600) for _ in procs]
    finally:
        for proc in procs:
            proc.join(timeout=10)
    return {k: float(np.mean([r[k] for r in rates])) for k in rates[0]}


#: The environment variable naming the directory of the throughput cache (default
#: ``$XDG_CACHE_HOME/bocurriculum``, else ``~/.cache/bocurriculum``).
CACHE_DIR_VAR = "BOCURRICULUM_CACHE_DIR"
#: The cache file's layout; a file of another one is ignored (and replaced).
CACHE_FORMAT = 1
#: How :func:`_measure` measures; a change of the method invalidates the cached rates.
PROBE = "rollout + 1 epoch x n_epochs; 100 policy steps"
_CACHE_ENTRIES = 64  # the newest kept
RATE_KEYS = ("train_s_per_step", "env_s_per_step")


def throughput_cache_path() -> Path | None:
    """Where the measured rates are cached: ``$BOCURRICULUM_CACHE_DIR/throughput.json``, else
    ``$XDG_CACHE_HOME/bocurriculum/throughput.json``, else ``~/.cache/bocurriculum/...``;
    ``None`` without a home directory."""
    if os.environ.get(CACHE_DIR_VAR):
        return Path(os.environ[CACHE_DIR_VAR]) / "throughput.json"
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    if xdg and os.path.isabs(xdg):  # the XDG spec: a relative value is ignored
        return Path(xdg) / "bocurriculum" / "throughput.json"
    try:
        return Path.home() / ".cache" / "bocurriculum" / "throughput.json"
    except RuntimeError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.partition(":")[2].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


#: The package's parts whose code runs in the measurement (the env, its family, the
#: curriculum wrapper, PPO's setup, the numerics): a change of theirs measures again.
_MEASURED_CODE = ("envs", "families", "training", "curriculum", "numerics.py")


def _source_digest() -> str:
    """A digest of the sources of :data:`_MEASURED_CODE`: a checkout whose env got faster,
    say, measures again though ``__version__`` is the same (and an edit elsewhere, of the
    report or the search, keeps the cached rates)."""
    import hashlib

    import bocurriculum

    root = Path(bocurriculum.__file__).parent
    h = hashlib.sha256()
    for part in _MEASURED_CODE:
        for path in sorted([root / part] if part.endswith(".py") else
                           (root / part).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            try:
                h.update(path.read_bytes())
            except OSError:
                pass
    return h.hexdigest()[:16]


def throughput_fingerprint(cfg: StudyConfig, processes: int = 1) -> dict[str, Any]:
    """What :func:`measure_throughput`'s rates depend on: the machine (CPU model, cores), the
    software (Python, bocurriculum and the sources the measurement runs, torch,
    Stable-Baselines3), the measurement itself, and the configuration fields :func:`_measure`
    reads (the env, the setting whose first stage it trains on, the PPO rollout and update
    sizes, the envs, numerics, threads and device) with the number of processes measured at
    once. The seed is not in it: it changes the tracks, not the speed."""
    import dataclasses
    import json
    import platform
    from importlib import metadata

    from bocurriculum import __version__

    def version(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return ""

    p, t = cfg.ppo, cfg.train
    fingerprint = {
        "machine": {"cpu": _cpu_model(), "cores": os.cpu_count(),
                    "arch": platform.machine(), "system": platform.system()},
        "software": {"python": ".".join(platform.python_version_tuple()[:2]),
                     "bocurriculum": __version__, "sources": _source_digest(),
                     "torch": version("torch"),
                     "stable_baselines3": version("stable_baselines3")},
        "probe": PROBE,
        "config": {"setting": cfg.setting, "env": dataclasses.asdict(cfg.env),
                   "ppo": {"n_steps": p.n_steps, "batch_size": p.batch_size,
                           "n_epochs": p.n_epochs, "net_arch": list(p.net_arch)},
                   "train": {"n_envs": t.n_envs, "numerics": t.numerics,
                             "torch_threads": t.torch_threads, "device": t.device}},
        "processes": processes,
    }
    return json.loads(json.dumps(fingerprint))  # as it reads back from the file


def _fingerprint_key(fingerprint: dict[str, Any]) -> str:
    import hashlib
    import json

    return hashlib.sha256(json.dumps(fingerprint, sort_keys=True).encode()).hexdigest()[:24]


def _read_cache(path: Path) -> dict[str, Any]:
    """The cache's entries; ``{}`` for a missing, unreadable, corrupt or other-format file."""
    import json

    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if (not isinstance(data, dict) or data.get("format") != CACHE_FORMAT
            or not isinstance(data.get("entries"), dict)):
        return {}
    return data["entries"]


def _valid_rates(rates: Any) -> bool:
    return isinstance(rates, dict) and all(
        isinstance(rates.get(k), (int, float)) and not isinstance(rates.get(k), bool)
        and math.isfinite(rates[k]) and rates[k] > 0 for k in RATE_KEYS)


def cached_throughput(cfg: StudyConfig, processes: int = 1, remeasure: bool = False
                      ) -> tuple[dict[str, float], str | None]:
    """:func:`measure_throughput`'s rates, measured once per :func:`throughput_fingerprint`
    and cached in :func:`throughput_cache_path`, with when the cached ones were measured
    (``None`` when measured now). ``remeasure`` measures again and replaces the entry. A
    cache that cannot be read or written is ignored: the rates are then measured.

    The rates only make the printed estimate: no study result depends on them."""
    from datetime import datetime

    from bocurriculum.errors import OutputError
    from bocurriculum.utils import write_json_atomic

    path = throughput_cache_path()
    fingerprint = throughput_fingerprint(cfg, processes)
    key = _fingerprint_key(fingerprint)
    entries = _read_cache(path) if path is not None else {}
    entry = entries.get(key)
    if (not remeasure and isinstance(entry, dict) and entry.get("fingerprint") == fingerprint
            and _valid_rates(entry.get("rates")) and isinstance(entry.get("measured"), str)):
        return {k: float(entry["rates"][k]) for k in RATE_KEYS}, entry["measured"]
    rates = measure_throughput(cfg, processes)
    if path is None:
        return rates, None
    entries = {k: v for k, v in entries.items() if isinstance(v, dict) and k != key}
    entries[key] = {"measured": datetime.now().isoformat(sep=" ", timespec="minutes"),
                    "rates": rates, "fingerprint": fingerprint}
    kept = sorted(entries, key=lambda k: str(entries[k].get("measured", "")))[-_CACHE_ENTRIES:]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, {"format": CACHE_FORMAT,
                                 "entries": {k: entries[k] for k in kept}})
    except (OSError, OutputError):
        pass  # a cache it cannot write: measured again next time
    return rates, None


def plan_counts(cfg: StudyConfig) -> dict[str, int]:
    """Training runs and test episodes of each step of a study (random search's confirmation
    counted in full, though points the BO confirmation trained are reused)."""
    plan, s, e = cfg.seed_plan(), cfg.search, cfg.eval
    schemes = cfg.study.schemes
    n_final = len(plan.final)
    levels = len(cfg.family.sets_of(cfg.setting).buckets)  # the family's difficulty levels
    per_model = (2 + e.compare_stochastic) * e.test_episodes + levels * e.bucket_episodes
    fixed = [n for n in schemes if not SCHEMES[n].searched]
    searched = [n for n in schemes if SCHEMES[n].searched]
    bo = "bo" in schemes
    return {
        "baseline_runs": len(fixed) * n_final,
        "search_runs": (len(plan.first) + (s.n_warmup - 1 + s.n_trials) * len(plan.search)
                        if bo else 0),
        "random_runs": s.n_trials * len(plan.search) if "random" in schemes else 0,
        # with a race: every round for every candidate, and the incumbent once (the worst case)
        "confirm_runs": (len(searched) * s.confirm_top * len(plan.confirm)
                         + (len(plan.confirm) if s.race_seeds and searched else 0)),
        "bo_runs": len(searched) * n_final,
        "test_episodes": len(schemes) * n_final * per_model,
    }


BESIDE_STEP = "baselines (beside the search)"


def search_width(cfg: StudyConfig) -> int:
    """The most runs the search step (warm-up, BO, confirmation) has in flight at once: all
    warm-up trials (the first with ``len(first)`` seeds), a BO batch, or the confirmation."""
    s, plan = cfg.search, cfg.seed_plan()
    return max(len(plan.first) + (s.n_warmup - 1) * len(plan.search),
               s.batch * len(plan.search), s.confirm_top * len(plan.confirm))


def beside_search_width(cfg: StudyConfig, n_runs: int) -> int:
    """How many of ``n_runs`` baseline runs to train at once beside the search, on the slots
    it can never fill (``search.parallel`` minus :func:`search_width`), or 0 (train them first,
    on every slot).

    Beside only when they fit in no more rounds of those slots than the BO phase has
    (``n_trials / batch``), so that they end before the search does, and the search keeps
    every slot it could use. On 2 cores (quick: 2 slots) no slot is free and this is 0; the
    paper preset on 16 slots (the search needs at most 7) trains its 10 baseline runs 9 at a
    time beside the search instead of a round before it.
    """
    s = cfg.search
    if n_runs <= 0 or "bo" not in cfg.study.schemes:
        return 0
    spare = s.parallel - search_width(cfg)
    if spare <= 0:
        return 0
    width = min(spare, n_runs)
    return width if math.ceil(n_runs / width) <= math.ceil(s.n_trials / s.batch) else 0


def estimate_seconds(cfg: StudyConfig, rates: dict[str, float]) -> dict[str, float]:
    """Wall-clock estimate of each step, from :func:`measure_throughput`'s rates."""
    cores = max(os.cpu_count() or 1, 1)
    par = max(1, min(cfg.search.parallel, cores))
    ep_steps = cfg.env.max_steps / cfg.env.frame_skip
    # Episodes of the validation runs inside training, stepped with the policy in the loop.
    eval_step = rates["env_s_per_step"]
    n_val = cfg.train.episodes / cfg.train.eval_every + 1
    score = cfg.search.final_eval_episodes if cfg.search.objective == "final_eval" else 0
    run = (cfg.total_timesteps * rates["train_s_per_step"]
           + (n_val * cfg.train.eval_episodes + score) * ep_steps * eval_step)
    n = plan_counts(cfg)
    # The search waits for earlier trials (batch): about batch * seeds runs can be in flight.
    beside = beside_search_width(cfg, n["baseline_runs"])  # on slots the search cannot use
    search_par = max(1, min(par, cfg.search.batch * cfg.search.seeds))
    # The searched schemes' runs and the tests share the slots (Study.final): the tests fill
    # the slots the last runs leave, so evaluation adds only what does not fit beside them.
    bo_runs = run * np.ceil(n["bo_runs"] / par)
    test_par = max(1, min(par * cfg.eval.workers, cores))
    tests = n["test_episodes"] * ep_steps * eval_step
    final = max(bo_runs, (n["bo_runs"] * run) / par + tests / test_par)
    rounds = cfg.final_rounds()
    extra = len(cfg.study.schemes) * (rounds[-1] - rounds[0])  # runs of the later rounds
    per_model = n["test_episodes"] / max(len(cfg.study.schemes) * rounds[0], 1)
    return {
        "training_run": run,
        "later_rounds": (run * np.ceil(extra / par)
                         + extra * per_model * ep_steps * eval_step / test_par) if extra else 0.0,
        "baselines": 0.0 if beside else run * np.ceil(n["baseline_runs"] / par),
        "search": run * np.ceil(n["search_runs"] / search_par),
        "random_search": run * np.ceil(n["random_runs"] / par),
        "confirmation": run * np.ceil(n["confirm_runs"] / par),
        "bo_runs": bo_runs,
        "evaluation": final - bo_runs,
    }


def _fmt(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 90 else f"{seconds:.0f} s"


def measured_difference_sd(cfg: StudyConfig, out: Path) -> tuple[float, int] | None:
    """The sd of a seed's paired difference (each scheme against the study's reference, on
    the hard test set) measured from the tested runs already in ``out``, with its degrees
    of freedom; ``None`` when ``out`` has none."""
    from bocurriculum.artefacts import StudyLayout
    from bocurriculum.stats import difference_sd

    try:
        summary = StudyLayout(out).read_eval_summary()
    except (OSError, ValueError, RuntimeError):  # damaged: the run's own check says so
        return None
    if summary is None:
        return None
    hard = "hard"  # the summary's label of the setting's hard set (kappa_hard, x_hard...)
    key = cfg.score.key  # the run score: the mean return, or study.score's metric
    scores: dict[str, dict[int, float]] = {}
    for scheme, by_seed in summary.agents.items():
        for seed, sets in by_seed.items():
            value = sets.get(hard, {}).get(key)
            if isinstance(value, (int, float)):
                scores.setdefault(scheme, {})[seed] = float(value)
    return difference_sd(scores, cfg.study.compared_with)


def power_line(cfg: StudyConfig, out: Path) -> str:
    """What the final seeds can resolve: the smallest paired difference at 80% power (exact,
    for the study's estimand), and, when the sd is measured, the seeds a difference of that
    size needs at the ends of the sd's own 95% interval."""
    from bocurriculum.stats import POWER, detectable_difference, sd_interval, seeds_range

    n = len(cfg.seed_plan().final)
    estimand = cfg.study.estimand
    measured = measured_difference_sd(cfg, out)
    spread = ""
    if measured is not None:
        sd, dof = measured
        source = f"measured in {out} ({dof} degrees of freedom)"
        lo, hi = sd_interval(sd, dof)
        target = cfg.study.detect if cfg.study.detect > 0 else detectable_difference(
            sd, n, power=POWER, estimand=estimand)
        if math.isfinite(target) and target > 0:
            few, many = seeds_range(target, sd, dof, power=POWER, estimand=estimand)
            spread = (f"; the sd's 95% interval [{lo:.3g}, {hi:.3g}] puts the seeds for "
                      f"{target:.3g} between {few} and "
                      f"{'more than 1000' if many is None else many}")
    else:  # where the stated sd comes from: the family's measurement, else CarRacing's
        from bocurriculum.stats import DEFAULT_DIFFERENCE_SD

        sd, family = cfg.study.detect_sd, cfg.family
        if family.detect_sd is not None and sd == family.detect_sd:
            source = (f"the detect_sd of family {family.name!r}, measured in its studies; no "
                      "tested runs in the output directory to measure it")
        elif family.name != "carracing" and sd == DEFAULT_DIFFERENCE_SD:
            source = (f"CarRacing's default ({DEFAULT_DIFFERENCE_SD:g}), not measured for this "
                      "family: set study.detect_sd (or declare the family's detect_sd)")
        else:
            source = "study.detect_sd, no tested runs in the output directory to measure it"
    chosen = (f" (chosen by study.detect = {cfg.study.detect:g})" if cfg.study.detect > 0
              else "; set study.detect to plan the seeds for a difference")
    smallest = detectable_difference(sd, n, power=POWER, estimand=estimand)
    if not math.isfinite(smallest):
        what = (f"give no verdict on the paired {estimand} difference at {POWER:.0%} power ("
                + ("a distribution-free verdict needs at least 5 paired seeds; "
                   if estimand == "median" else "")
                + "set eval.seeds or study.detect)")
        return (f"  power: {n} final seeds {what}; sd of a seed's difference {sd:.3g}, "
                f"{source}")
    return (f"  power: {n} final seeds resolve a paired {estimand} difference of "
            f"{smallest:.3g} at {POWER:.0%} power (exact, normal differences){chosen}; sd "
            f"of a seed's difference {sd:.3g}, {source}{spread}")


def _levels_part(levels: tuple[str, ...], episodes: int) -> str:
    """``; 3 levels (lvl_a, lvl_b, lvl_c) x 10`` of the test line: the family's level sets,
    the first and last of more than three; empty without levels."""
    if not levels:
        return ""
    names = ", ".join(levels) if len(levels) <= 3 else f"{levels[0]}..{levels[-1]}"
    return f"; {len(levels)} level{'s' if len(levels) != 1 else ''} ({names}) x {episodes}"


def describe_plan(cfg: StudyConfig, out: Path, measure: bool = True,
                  remeasure: bool = False) -> str:
    """A few lines saying what will run, and how long it should take on this machine
    (from rates measured once per machine and configuration: :func:`cached_throughput`;
    ``remeasure`` measures them again)."""
    setting = cfg.setting_obj
    sets = cfg.family.sets_of(cfg.setting)  # the family's test sets of the setting
    s, e = cfg.search, cfg.eval
    p = cfg.seed_plan()
    n = plan_counts(cfg)
    fixed = [n for n in cfg.study.schemes if not SCHEMES[n].searched]
    rules = {"default": "(" + ", ".join(
                 f"{v:g}" for v in default_curriculum(cfg).stages[0].params.values()) + ")",
             "manual": f"changepoints {setting.manual_curriculum(cfg.train.episodes).changepoints}"}
    total_runs = sum(v for k, v in n.items() if k.endswith("_runs"))
    lines = [
        (f"study: family '{cfg.family.name}', setting '{cfg.setting}', preset "
         f"'{cfg.preset}' -> {out}"),
        (f"  each training run: {cfg.total_timesteps:,} timesteps (~{cfg.train.episodes} "
         f"nominal episodes of {cfg.family.episode_steps(cfg.env)} steps, "
         + ("no longer: the package ends them there" if cfg.family.time_limit == "package"
            else "the env keeps its own time limit")
         + f"; curricula count {cfg.train.unit}), {cfg.env.obs_type} observations, "
         f"{cfg.train.n_envs} envs, validation every {cfg.train.eval_every} episodes"),
        (f"  schemes: {', '.join(cfg.study.schemes)}"
         + ("" if cfg.score.is_return else
            f"; runs scored by {cfg.score.name} ({cfg.score.direction}d: study.score)")),
        ("  1. baselines: " + ", ".join(
            f"{SCHEMES[f].label}" + (f" {rules[f]}" if f in rules else "") for f in fixed)
         + f"; {len(p.final)} seeds each {list(p.final)}") if fixed else "  1. baselines: none",
    ]
    beside = beside_search_width(cfg, n["baseline_runs"])
    if beside:
        lines[-1] += (f"; beside the search, {beside} at once on the "
                      f"{s.parallel - search_width(cfg)} of the {s.parallel} slots it cannot "
                      "use")
    if "bo" in cfg.study.schemes:
        lines += [
            (f"  2. BO search: {s.n_warmup} warm-up + {s.n_trials} trials x {len(p.search)} "
             f"seeds {list(p.search)} (first warm-up trial: {len(p.first)} seeds), batch "
             f"{s.batch}, objective {s.objective}; bounds "
             f"{cfg.search_space.bounds()}{cfg.search_space.description}"),
            (f"     confirmation: top {s.confirm_top} by GP posterior mean x {len(p.confirm)} "
             f"fresh seeds {list(p.confirm)}, validation episodes only"
             + (f"; raced against the {s.incumbent} curriculum in rounds of "
                f"{list(cfg.race_rounds())} seeds, a candidate resolved worse dropped"
                if s.race_seeds else "")),
        ]
    if "random" in cfg.study.schemes:
        lines.append(f"  3. random search: the shared warm-up + {s.n_trials} random points x "
                     f"{len(p.search)} seeds; top {s.confirm_top} by observed mean confirmed "
                     "the same way")
    searched = [SCHEMES[x].label for x in cfg.study.schemes if SCHEMES[x].searched]
    if searched:
        lines.append(f"  4. {' and '.join(searched)}: {len(p.final)} fresh seeds {list(p.final)}")
    lines += [
        (f"  5. test: {len(cfg.study.schemes)} schemes x {len(p.final)} seeds x ({sets.easy}, "
         f"{sets.hard}{f', {sets.hard} stochastic' if e.compare_stochastic else ''}: "
         f"{e.test_episodes} episodes{_levels_part(sets.buckets, e.bucket_episodes)}), "
         f"model_{e.model}"),
        (f"  6. report: paired {cfg.study.estimand} verdicts over the {len(p.final)} seeds "
         f"(primary {' - '.join(cfg.study.primary_comparison() or ('none',))}, the others "
         f"Holm-adjusted); "
         f"{total_runs} training runs in all, {s.parallel} at once ({s.executor})"),
    ]
    rounds = cfg.final_rounds()
    if len(rounds) > 1:
        pair = cfg.study.primary_comparison()
        lines.append(
            f"  rounds: the final comparison adds paired seeds in rounds of {list(rounds)} "
            f"(seeds {list(p.reserve)}) to every scheme until {' - '.join(pair or ('-',))} is "
            f"resolved ({cfg.study.spending} alpha spending) or the cap is reached; at the "
            f"cap {len(cfg.study.schemes) * (rounds[-1] - rounds[0])} more runs")
    if len(cfg.study.schemes) > 1:
        lines.append(power_line(cfg, out))
    k = 0
    for i, line in enumerate(lines):  # number the steps this study has
        if line[:2] == "  " and line[2:3].isdigit() and line[3:5] == ". ":
            k += 1
            lines[i] = f"  {k}. {line[5:]}"
    if measure:
        cores = max(os.cpu_count() or 1, 1)
        rates, measured = cached_throughput(
            cfg, processes=max(1, min(cfg.search.parallel, cores)), remeasure=remeasure)
        est = estimate_seconds(cfg, rates)
        total = sum(v for k, v in est.items() if k not in ("training_run", "later_rounds"))
        steps = [("baselines", "baselines"), ("search", "search"),
                 ("random_search", "random search"), ("confirmation", "confirmation"),
                 ("bo_runs", "searched schemes' runs"),
                 ("evaluation", "evaluation (beyond what fits beside them)")]
        parts = ", ".join(f"{label} {_fmt(est[key])}" for key, label in steps if est[key] > 0)
        lines.append(
            f"  measured {1 / rates['train_s_per_step']:,.0f} training timesteps/s"
            + (f" (cached, measured {measured})" if measured else "")
            + "; estimate: "
            f"one run {_fmt(est['training_run'])}; {parts}: about {_fmt(total)} in all "
            "(finished steps are reused)"
            + (f"; the later rounds, if all run, another {_fmt(est['later_rounds'])} (at most "
               f"{_fmt(total + est['later_rounds'])})" if est["later_rounds"] else "")
        )
    return "\n".join(lines)
