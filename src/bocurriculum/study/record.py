"""The study's record: its directory, its configuration's identity, the numerics fingerprint
of the machines it runs on, the timings of its steps, and the executors its steps use.

:class:`StudyRecord` is the base every step of the study builds on (``baselines``,
``search_step``, ``final``); it trains nothing itself. ``STUDY/study.json``
(:class:`~bocurriculum.artefacts.StudyMeta`) holds what it records: the configuration's
identity (a different one is refused on resume), the schemes and the reference of the report,
the fingerprint, each step's wall and busy seconds, and the formats of the study's other
artefacts. Every path of the study directory is its :class:`~bocurriculum.artefacts.
StudyLayout`'s (:attr:`StudyRecord.layout`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

from bocurriculum.artefacts import StudyLayout, StudyMeta
from bocurriculum.config import StudyConfig, strip_not_results
from bocurriculum.errors import ConfigError, ResumeError


def count_rows(path: Path) -> int:
    """Data rows of a CSV file with a header (0 when it does not exist yet): the episodes a
    run in progress has logged, for the progress bars."""
    try:
        with path.open() as f:
            return max(sum(1 for _ in f) - 1, 0)
    except FileNotFoundError:
        return 0


class StudyRecord:
    """A study directory, what it records, and the executors of its steps."""

    def __init__(self, cfg: StudyConfig, out: str | Path, progress: bool = True):
        self.cfg = cfg
        self.dir = Path(out)
        #: where every file of the study lives; it reads and writes the artefacts
        self.layout = StudyLayout(self.dir)
        self.progress = progress
        self.family = cfg.family
        self.sets = self.family.sets_of(cfg.setting)
        #: slots the steps of this thread may use (fewer while the baselines train beside)
        self.width = cfg.search.parallel
        self._fingerprint: dict = {}  # the workers' numerics, once checked (check_numerics)
        #: the final comparison's seeds of the round in progress (``seed_plan().final`` the
        #: first; :meth:`bocurriculum.study.final.FinalStep.next_round` the later ones)
        self.final_seeds: tuple[int, ...] = cfg.seed_plan().final
        #: the round in progress, 1-based: steps of later rounds are timed apart
        self.round = 1

    def validate(self) -> None:
        """Checks that need the setting and the budget together, before any work starts."""
        import bocurriculum.training  # noqa: F401 - its import registers Syllabus's samplers
        from bocurriculum.curriculum import sampler_class
        from bocurriculum.schemes import SCHEMES
        from bocurriculum.search.space import validate_bounds

        # each scheme's sampler: an optional extra missing fails now, with the install
        # command; so does a family it cannot drive
        for sampling, name in {SCHEMES[n].sampling: n for n in self.cfg.study.schemes}.items():
            try:
                sampler_class(sampling).check(self.family)
            except ConfigError as err:
                raise ConfigError(f"study.schemes: {name!r}: {err}; drop the schemes of "
                                  f"sampling {sampling!r}") from err
        if self.cfg.train.callbacks:  # they load and construct here, not in a worker later
            from bocurriculum.training.callbacks import load_callbacks

            load_callbacks(self.cfg.train.callbacks)
        setting = self.cfg.setting_obj
        self.family.probe(setting.stages, self.cfg.env.kwargs())
        if self.video_skipped:
            self.say(f"video skipped: {self.video_skipped}; the study runs without it "
                     "(eval.video = false turns this check off)")
        budget = self.cfg.train.episodes
        space = self.cfg.search_space
        bounds = space.bounds()
        try:
            validate_bounds(bounds)
            setting.manual_curriculum(budget)
            space.warmup(self.cfg.search.n_warmup)
        except ValueError as err:
            raise ConfigError(
                f"train.episodes = {budget} is too small for setting '{setting.name}' "
                f"(its BO bounds scale to {bounds}): {err}; use more episodes or fewer "
                "search.n_warmup"
            ) from err

    def open(self, validate: bool = True) -> None:
        """Create or reopen the study directory (``validate``: run :meth:`validate` first;
        the CLI has already)."""
        if validate:
            self.validate()
        self.dir.mkdir(parents=True, exist_ok=True)
        config = self.cfg.identity()

        def opened(meta: StudyMeta | None) -> StudyMeta:
            if meta is not None and strip_not_results(meta.config) != config:
                diff = sorted(k for k in config if meta.config.get(k) != config[k])
                raise ResumeError(
                    f"{self.dir} holds a study with another configuration (differs in "
                    f"{diff}); use another --out directory, or the same preset and --config "
                    "as before")
            if meta is None:
                meta = StudyMeta(config=config, setting=self.cfg.setting)
            meta = dataclasses.replace(
                meta, reference=self.cfg.study.compared_with,  # the report's reference
                primary=tuple(self.cfg.study.primary_comparison() or ()),
                estimand=self.cfg.study.estimand,
                rounds=tuple(self.cfg.final_rounds()),  # the final comparison's rounds
                spending=self.cfg.study.spending,
                schemes=tuple(self.cfg.study.schemes),  # for `bocurriculum status`
                parallel=self.cfg.search.parallel)
            return self.layout.record_formats(meta)  # of the artefacts not written yet

        self.layout.update_meta(opened)

    def check_numerics(self, ex=None) -> dict:
        """Every place work runs (each Ray node, or one local worker) reports its numerics
        fingerprint before anything trains: they must agree with each other and with the one
        this study was started under (``study.json``), else a one-line ResumeError (unless
        mixing is allowed: ``--allow-mixed-fingerprints``). Returns the fingerprint. The
        study's first executor does it (:meth:`_executor`, on that executor: no second Ray
        is started for it); ``ex=None`` probes on an executor of its own."""
        from bocurriculum import numerics

        t = self.cfg.train
        if ex is None:
            with self._executor():  # the first executor checks (below)
                return self._fingerprint
        prints = ex.probe_all(numerics.probe, t.numerics, t.torch_threads, t.device)
        return self._check_fingerprints(prints)

    def _check_fingerprints(self, prints: list[dict], what: str = "work on another node of "
                            "the Ray cluster") -> dict:
        """``prints`` must agree with each other and with ``study.json``'s (stored there when
        it has none); a one-line ResumeError otherwise (unless mixing is allowed)."""
        from bocurriculum import numerics

        prints = [p for p in prints if p]  # results from before fingerprints carry none
        if not prints:
            return self._fingerprint
        fp = prints[0]
        for other in prints[1:]:
            diffs = numerics.differences(fp, other)
            if diffs and not numerics.mixing_allowed():
                raise numerics.mixed_error(what, diffs)
        if not self._fingerprint:  # said once, not again with every result
            for line in numerics.warnings_for(fp):
                self.say(f"warning: {line}")

        def checked(meta: StudyMeta | None) -> StudyMeta | None:
            if meta is None:  # not opened (no study.json): nothing to compare or keep
                return None
            if meta.fingerprint is None:
                return dataclasses.replace(meta, fingerprint=fp)
            diffs = numerics.differences(meta.fingerprint, fp)
            if diffs and not numerics.mixing_allowed():
                raise numerics.mixed_error(f"the study in {self.dir}", diffs)
            return meta

        self.layout.update_meta(checked)
        self._fingerprint = fp
        return fp

    def _check_test_fingerprint(self, fp: dict | None, prints: dict, what: str) -> None:
        """An agent's test must share the fingerprint of the tests before it and, when the
        study trains on the CPU (as tests always run), the study's."""
        from bocurriculum import numerics

        if not fp:
            return
        if self.cfg.train.device == "cpu":
            self._check_fingerprints([fp], what)
        earlier = next((p for by_seed in prints.values() for p in by_seed.values() if p), None)
        diffs = numerics.differences(earlier, fp) if earlier else []
        if diffs and not numerics.mixing_allowed():
            raise numerics.mixed_error(what, diffs)

    def _timing(self, step: str, seconds: float, busy: float | None = None,
                beside: str | None = None, slots: float | None = None) -> None:
        """Add ``seconds`` of wall-clock time to ``step``, and ``busy`` seconds its training
        runs were in flight out of ``self.width`` (the step's slots) x ``seconds``
        slot-seconds, so that the report can say how full the training slots were. ``busy`` is the workers' own time for the final-comparison runs and the
        journal's submit-to-result time (start-up included) for search runs; a failed
        attempt's time and a step that fails are not counted. ``beside``: the step this one
        ran beside (its time overlaps that one's and is not added to the total); ``slots``:
        its slot-seconds, where not ``self.width`` x ``seconds``."""

        def timed(meta: StudyMeta | None) -> StudyMeta:
            if meta is None:
                raise ResumeError(f"{self.layout.study_json} is missing: open the study first")
            timings = {**meta.timings, step: round(seconds + meta.timings.get(step, 0.0), 1)}
            kept, besides = dict(meta.busy), dict(meta.beside)
            if busy is not None:
                used, kept_slots = kept.get(step, (0.0, 0.0))
                had = self.width * seconds if slots is None else slots
                kept[step] = (round(used + busy, 1), round(kept_slots + had, 1))
            if beside is not None:
                besides[step] = beside
            return dataclasses.replace(meta, timings=timings, busy=kept, beside=besides)

        self.layout.update_meta(timed)

    def _check_journal(self, journal) -> None:
        """The search runs' fingerprints (their journal metrics) against the study's: where
        the executor does not probe before work (Ray), this is where a node that computes
        other numbers is found."""
        prints = [r.metrics.get("fingerprint") or {} for r in journal.runs()
                  if r.status == "done"]
        self._check_fingerprints(prints, "a search run in the journal")

    @staticmethod
    def _journal_busy(journal, since: float, until: float = math.inf) -> float:
        """Seconds of the journal's runs whose latest attempt started in ``[since, until)``
        (epoch seconds) and ended."""
        return float(sum(r.duration for r in journal.runs()
                         if r.duration is not None and r.started is not None
                         and since <= r.started < until))

    def wants_video(self) -> bool:
        """Whether the study ends with the BO agent's video (``eval.video`` and a BO
        scheme)."""
        return self.cfg.eval.video and "bo" in self.cfg.study.schemes

    def video_spec(self):
        """The episode of the video: the first test episode of the last (hardest) level."""
        from bocurriculum.evaluation.sets import episode_specs

        return episode_specs(self.family.eval_set(self.sets.buckets[-1]), 1, "test")[0]

    @functools.cached_property
    def video_skipped(self) -> str | None:
        """Why the study's video cannot be recorded (the env cannot render), or None: probed
        once, when first asked (by :meth:`validate`, else at the video), and only when the
        study wants the video of a family not declared to render (``EnvFamily.renders``)."""
        if not self.wants_video() or self.family.renders:
            return None
        if self.family.renders is False:
            return f"family {self.family.name!r} declares renders = False"
        spec = self.video_spec()
        return self.family.probe_render(spec.params, self.cfg.env.kwargs(), seed=spec.seed)

    def say(self, text: str) -> None:
        if self.progress:
            print(text, flush=True)

    def _executor(self, parallel: int | None = None):
        from bocurriculum import numerics
        from bocurriculum.executors import make_executor

        s = self.cfg.search
        numerics.apply(self.cfg.train.numerics)  # before the executor starts: workers inherit
        ex = make_executor(s.executor, parallel or self.width, s.ray_address or None,
                           env_vars=numerics.environment(self.cfg.train.numerics))
        if not self._fingerprint and ex.probe_before_work:  # compare before any training
            try:
                self.check_numerics(ex)
            except BaseException:
                ex.shutdown()
                raise
        return ex

    def run_dir(self, scheme: str, seed: int) -> Path:
        """The final-comparison training run of one scheme and seed."""
        return self.layout.run_dir(scheme, seed)
