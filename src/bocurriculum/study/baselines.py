"""The baselines step: every scheme that needs no search (PPO-Default, the manual curriculum,
hard-only, ...) trained with every final seed, before the search or beside it on the slots it
cannot fill. Also the one way a final-comparison run is submitted and taken back, which the
final step uses for the searched schemes' runs.
"""

from __future__ import annotations

import contextlib
import threading
import time
from pathlib import Path

from bocurriculum.artefacts import StudyLayout
from bocurriculum.config import from_dict
from bocurriculum.executors.files import shipped_files, write_files
from bocurriculum.study.estimate import BESIDE_STEP, beside_search_width
from bocurriculum.study.record import StudyRecord, count_rows
from bocurriculum.study.schemes import SCHEMES, scheme_curriculum
from bocurriculum.training import train


def _train_scheme(config: dict, scheme: str, seed: int, run_dir: str,
                  point: list[int] | None = None, root: str | None = None) -> dict:
    """Worker entry point: one (scheme, seed) run of the final comparison (module level, so
    it pickles). With ``root`` (the study directory) the run's result files come back as
    bytes keyed by their path under it, for a driver that shares no filesystem with the
    worker (a multi-node Ray cluster)."""
    t0 = time.perf_counter()
    cfg = from_dict(config)
    curriculum, lr = scheme_curriculum(cfg, scheme, point)
    res = train(cfg, curriculum, run_dir, learning_rate=lr, scheme=scheme, seed=seed,
                progress=False,
                prefixes=StudyLayout(root).prefixes if root is not None else None)
    files = shipped_files(Path(run_dir), Path(root)) if root is not None else {}
    # busy_seconds: this call's time in the worker (wall_seconds adds earlier sessions')
    return {"run_dir": res.run_dir, "wall_seconds": res.wall_seconds, "files": files,
            "busy_seconds": time.perf_counter() - t0, "fingerprint": res.fingerprint}


class Baselines(StudyRecord):
    """Final-comparison training runs: the fixed schemes' step, and the submit/take of any
    final run."""

    def _untrained(self, schemes) -> list[tuple[str, int]]:
        """The (scheme, final seed) runs of ``schemes`` not finished yet."""
        return [(sc, sd) for sc in schemes for sd in self.final_seeds
                if not self.layout.run_summary(sc, sd).exists()]

    def _submit_run(self, ex, key, scheme: str, seed: int, point: list[int] | None) -> None:
        """One final-comparison run as a unit on ``ex``; its outcome goes to
        :meth:`_take_run`."""
        ex.submit(key, _train_scheme, self.cfg.to_dict(), scheme, seed,
                  str(self.run_dir(scheme, seed)), point, str(self.dir))

    def _take_run(self, outcome) -> float:
        """Write a finished run's result files (they come back as bytes, so the runs need no
        filesystem shared with the workers; identical ones are skipped); its busy seconds."""
        if not outcome.ok:
            raise RuntimeError(f"training {outcome.key} failed:\n{outcome.value}")
        self._check_fingerprints([outcome.value.get("fingerprint") or {}],
                                 f"the final-comparison run {outcome.key}")
        write_files(self.dir, outcome.value.get("files") or {})
        return float(outcome.value.get("busy_seconds") or 0.0)

    def _episodes_done(self, runs) -> int:
        """Training episodes the final-comparison ``runs`` have logged (progress bars)."""
        eps = self.cfg.train.episodes
        return sum(min(count_rows(self.run_dir(sc, sd) / "episodes.csv"), eps)
                   for sc, sd in runs)

    def _train_final(self, schemes: tuple[str, ...], step: str,
                     parallel: int | None = None, stop: threading.Event | None = None,
                     beside: str | None = None) -> tuple[float, float] | None:
        """Train the unsearched ``schemes`` x the final seeds, as one batch of parallel units
        on the executor, so that no slot idles while a run of any of them waits.
        ``parallel``: slots (default ``self.width``); ``stop``: return early when set;
        ``beside``: the step these runs train beside, which then records no timing and
        returns ``(seconds, busy seconds)`` for the caller to record."""
        todo = self._untrained(schemes)
        if not todo:
            self.say(f"{step}: done before, reused")
            return None
        from tqdm.auto import tqdm

        t0 = time.perf_counter()
        busy = 0.0
        eps = self.cfg.train.episodes
        where = f", beside the {beside}" if beside else ""
        bar = tqdm(total=eps * len(todo), desc=f"{step} ({', '.join(schemes)} x "
                   f"{len(self.final_seeds)} seeds{where})", unit="ep",
                   disable=not self.progress, dynamic_ncols=True, position=1 if beside else None)
        with self._executor(parallel) as ex:
            for scheme, seed in todo:
                self._submit_run(ex, (scheme, seed), scheme, seed, None)
            left = set(todo)
            while left:
                if stop is not None and stop.is_set():  # the steps beside it failed
                    bar.close()
                    return None
                for outcome in ex.wait(timeout=2.0):
                    left.discard(outcome.key)
                    try:
                        busy += self._take_run(outcome)
                    except RuntimeError:
                        bar.close()
                        raise
                bar.n = self._episodes_done(todo)
                bar.refresh()
        bar.close()
        if beside:
            return time.perf_counter() - t0, busy
        self._timing(step, time.perf_counter() - t0, busy)
        return None

    def _in_round(self, step: str) -> str:
        """A step's name in the round in progress (rounds after the first are timed apart)."""
        return step if self.round == 1 else f"{step} (round {self.round}, {len(self.final_seeds)} seeds)"

    def _fixed_schemes(self) -> tuple[str, ...]:
        return tuple(n for n in self.cfg.study.schemes if not SCHEMES[n].searched)

    def baselines(self) -> None:
        """Train every scheme that needs no search (PPO-Default, the manual curriculum, ...)
        with every final seed."""
        fixed = self._fixed_schemes()
        if fixed:
            self._train_final(fixed, self._in_round("baselines"))

    @contextlib.contextmanager
    def baselines_beside_search(self):
        """Train the baselines beside the BO search run in this context, on the slots it can
        never fill (:func:`~bocurriculum.study.estimate.beside_search_width`), or before it, on
        every slot, where there are none (or the search has begun already: a resumed study).
        Beside: a thread trains them with their own executor of that many slots while the
        search gets the rest; leaving the context waits for them (and stops them when the
        search failed or was interrupted). Their time is recorded as the step
        ``BESIDE_STEP``, not added to the study's total; its slot-seconds are their slots x
        the whole context, idle ones included; waiting for them after the search, if at all,
        is a step of its own."""
        fixed = self._fixed_schemes()
        todo = self._untrained(fixed)
        begun = self.layout.journal.exists()
        width = 0 if begun else beside_search_width(self.cfg, len(todo))
        if not width:
            self.baselines()
            yield
            return
        result: list = []
        stop = threading.Event()

        def train_baselines() -> None:
            try:
                result.append(self._train_final(fixed, "baselines", parallel=width, stop=stop,
                                                beside="search"))
            except BaseException as err:  # noqa: BLE001 - raised in the main thread
                result.append(err)
                self.say(f"baselines: failed ({type(err).__name__}); the search goes on, "
                         "and the study stops after it")

        parallel = self.cfg.search.parallel
        self.say(f"baselines: {len(todo)} runs beside the search, {width} at once on slots "
                 f"it cannot use (it keeps {parallel - width} of {parallel})")
        # a Ray the study owns for both (an executor that started Ray stops it at its end)
        owner = self._executor() if self.cfg.search.executor == "ray" else contextlib.nullcontext()
        t0 = time.perf_counter()
        with owner:
            thread = threading.Thread(target=train_baselines, name="baselines", daemon=True)
            self.width = parallel - width
            thread.start()
            try:
                try:
                    yield
                except BaseException:
                    stop.set()
                    raise
                finally:
                    t_search = time.perf_counter()
                    try:
                        thread.join()
                    except BaseException:  # e.g. Ctrl-C while waiting: stop them, then go
                        stop.set()
                        thread.join()
                        raise
            finally:
                self.width = parallel
        if result and isinstance(result[0], BaseException):
            raise result[0]
        if result and result[0] is not None:
            seconds, busy = result[0]
            self._timing(BESIDE_STEP, seconds, busy, beside="search",
                         slots=width * (time.perf_counter() - t0))
        wait = time.perf_counter() - t_search
        if wait > 1.0:
            self._timing("waiting for the baselines", wait)
