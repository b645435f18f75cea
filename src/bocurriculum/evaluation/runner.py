"""Running evaluation episodes fast: environments stepped in lockstep so the policy sees a
batch of observations per call, and the episode list spread over worker processes.

A *policy factory* builds the policy inside the process that runs the episodes:
``factory(envs, seeds) -> policy`` (``seeds``: the episode seeds, e.g. to seed sampling per
episode so results do not depend on batching) where ``policy(obs_batch, active) -> actions``
(``active`` is the boolean mask of envs still running). It must be picklable when ``workers > 1`` (for example
:class:`bocurriculum.training.policy.ModelPolicy`).
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from bocurriculum.evaluation.metrics import EpisodeResult
from bocurriculum.evaluation.sets import EpisodeSpec

PolicyFactory = Callable[[list, list], Callable[[np.ndarray, np.ndarray], np.ndarray]]


def run_batch(
    specs: Sequence[EpisodeSpec], factory: PolicyFactory, env_kwargs: dict, family
) -> list[EpisodeResult]:
    """Run ``specs`` at once, one env of ``family`` each, in this process."""
    opened = [family.open(spec.params, env_kwargs, seed=spec.seed) for spec in specs]
    envs = [env for env, _ in opened]
    obs = np.stack([o for _, o in opened])
    policy = factory(envs, [spec.seed for spec in specs])
    active = np.ones(len(envs), dtype=bool)
    returns = np.zeros(len(envs))
    lengths = np.zeros(len(envs), dtype=np.int64)
    infos: list[dict] = [{} for _ in envs]
    while active.any():
        actions = policy(obs, active)
        for k in np.flatnonzero(active):
            o, r, term, trunc, info = envs[k].step(actions[k])
            obs[k] = o
            returns[k] += r
            lengths[k] += 1
            if term or trunc:
                active[k] = False
                infos[k] = info
    for env in envs:
        env.close()
    return [
        EpisodeResult(seed=spec.seed, psi=spec.psi, episode_return=float(returns[k]),
                      length=int(lengths[k]),
                      metrics=tuple(family.episode_metrics(infos[k]).items()))
        for k, spec in enumerate(specs)
    ]


def _run_chunks(chunks, factory, env_kwargs, family):
    from bocurriculum import numerics

    numerics.apply()  # a spawned worker: started with the driver's pins (see evaluate)
    numerics.configure_torch(numerics.current_mode())  # one thread; oneDNN off if portable
    out = []
    for chunk in chunks:
        out.extend(run_batch(chunk, factory, env_kwargs, family))
    return out


def evaluate(
    specs: Sequence[EpisodeSpec],
    factory: PolicyFactory,
    env_kwargs: dict | None,
    family,
    workers: int = 1,
    batch_size: int = 16,
    progress: Callable[[int], None] | None = None,
) -> list[EpisodeResult]:
    """Run every episode of ``specs``; results come back in the order of ``specs``.

    Args:
        specs: the episodes (from :func:`bocurriculum.evaluation.sets.episode_specs`).
        factory: builds the policy in the process that runs the episodes.
        env_kwargs: env arguments besides the parameters (``family.kwargs(cfg.env)``).
        family: the env family (:class:`bocurriculum.families.EnvFamily`) that makes the
            envs.
        workers: processes; ``1`` runs here.
        batch_size: envs stepped in lockstep per batch.
        progress: called with the number of episodes just finished.

    The numerics of this process's mode are pinned first (:func:`bocurriculum.numerics.apply`),
    so that the spawned workers start with them.
    """
    from bocurriculum import numerics

    numerics.apply()
    env_kwargs = dict(env_kwargs or {})
    specs = list(specs)
    batches = [specs[i : i + batch_size] for i in range(0, len(specs), batch_size)]
    if workers <= 1 or len(batches) == 1:
        results = []
        for batch in batches:
            results.extend(run_batch(batch, factory, env_kwargs, family))
            if progress:
                progress(len(batch))
        return results
    results_by_batch: dict[int, list[EpisodeResult]] = {}
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {
            pool.submit(_run_chunks, [batch], factory, env_kwargs, family): i
            for i, batch in enumerate(batches)
        }
        from concurrent.futures import as_completed

        for fut in as_completed(futures):
            i = futures[fut]
            results_by_batch[i] = fut.result()
            if progress:
                progress(len(batches[i]))
    return [r for i in range(len(batches)) for r in results_by_batch[i]]
