"""The final step: the curricula the searches chose trained with every final seed, and every
(scheme, seed) agent tested on the same paired test episodes, as one batch of units on the
executor (``eval/{scheme}/seed_SS/{set}.csv``, ``eval/summary.json``,
``eval/fingerprints.json``); then the video of the BO agent.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from bocurriculum.artefacts import EvalSummary
from bocurriculum.config import from_dict
from bocurriculum.evaluation import episode_specs, evaluate, summarize, write_csv
from bocurriculum.study.baselines import Baselines
from bocurriculum.study.trial import model_file
from bocurriculum.training import ModelPolicy, TrainResult
from bocurriculum.utils import write_json_atomic


def _evaluate_agent(config: dict, model_name: str, model: bytes,
                    jobs: list[tuple[str, str, int, str]]) -> dict:
    """Worker entry point: one agent's test episodes, ``jobs`` = ``(label, set name,
    episodes, policy mode)``, with ``eval.workers`` processes. The model comes as bytes
    (the worker may share no filesystem with the driver); the results go back as
    ``{label: [EpisodeResult, ...]}``, with the worker's numerics fingerprint."""
    import tempfile

    from bocurriculum import numerics

    t0 = time.perf_counter()
    cfg = from_dict(config)
    numerics.configure_torch(cfg.train.numerics)  # one thread, as evaluation workers ran
    e = cfg.eval
    out = {}
    with tempfile.TemporaryDirectory(prefix="bocurriculum-eval-") as tmp:
        path = Path(tmp) / model_name
        path.write_bytes(model)
        for label, set_name, n, mode in jobs:
            specs = episode_specs(cfg.family.eval_set(set_name), n, "test")
            out[label] = evaluate(specs, ModelPolicy(path=str(path), mode=mode),
                                  cfg.env.kwargs(), cfg.family, workers=e.workers,
                                  batch_size=e.batch_size)
    return {"results": out, "busy_seconds": time.perf_counter() - t0,
            "fingerprint": numerics.fingerprint("cpu")}  # the tests run on the CPU


class FinalStep(Baselines):
    """The searched schemes' runs and every agent's test."""

    def _model(self, scheme: str, seed: int) -> str:
        run_dir = self.run_dir(scheme, seed)
        # the run finished (raises if its summary is missing)
        TrainResult.load(run_dir, self.layout.format_of("run_summary"))
        return str(run_dir / model_file(self.cfg))

    def evaluation_jobs(self) -> list[tuple[str, int, str, str, int]]:
        """``(scheme, seed, set name, file label, episodes)`` of the final evaluation."""
        e, sets = self.cfg.eval, self.sets
        jobs = []
        for scheme in self.cfg.study.schemes:
            for seed in self.final_seeds:
                jobs.append((scheme, seed, sets.hard, "hard", e.test_episodes))
                jobs.append((scheme, seed, sets.easy, "easy", e.test_episodes))
                if e.compare_stochastic:
                    jobs.append((scheme, seed, sets.hard, "hard_stochastic", e.test_episodes))
                for i, b in enumerate(sets.buckets):
                    jobs.append((scheme, seed, b, f"bucket{i + 1}", e.bucket_episodes))
        return jobs

    def _chosen_points(self) -> dict[str, list[int]]:
        """The curricula the searches chose: ``{"bo": point, "random": point}`` (the searched
        schemes of the study)."""
        chosen = {}
        for scheme, read in (("bo", self.layout.read_best),
                             ("random", self.layout.read_random_best)):
            if scheme in self.cfg.study.schemes:
                pick = read()
                if pick is None:
                    raise FileNotFoundError(f"{self.dir}: the {scheme} search has picked no "
                                            "curriculum yet (run its search first)")
                chosen[scheme] = list(pick.point)
        return chosen

    def final(self) -> EvalSummary:
        """Train the curricula the searches chose (BO, random search) with every final seed,
        and test every (scheme, seed) agent on the same test episodes, as one batch of units
        on the executor: an agent's test starts as soon as its training is done and a slot
        is free, so no slot idles while any of this work waits (e.g. during an odd last
        training run). Per-episode CSVs and ``eval/summary.json`` (``{scheme: {seed: {label:
        summary}}}``) are written after each agent. The step is "bo runs and evaluation"
        (or "bo and random runs and evaluation"; "evaluation" without a searched scheme)."""
        from tqdm.auto import tqdm

        chosen = self._chosen_points()
        step = self._in_round(f"{' and '.join(chosen)} runs and evaluation" if chosen
                              else "evaluation")
        train_todo = self._untrained(chosen)
        layout = self.layout
        layout.eval.mkdir(exist_ok=True)
        summary = layout.read_eval_summary() or EvalSummary()
        prints_path = layout.fingerprints  # {scheme: {seed: the tester's fingerprint}}
        prints = json.loads(prints_path.read_text()) if prints_path.exists() else {}
        e = self.cfg.eval
        todo: dict[tuple[str, int], list[tuple[str, str, int, str]]] = {}
        for scheme, seed, set_name, label, n in self.evaluation_jobs():
            if label not in summary.labels(scheme, seed):
                mode = "stochastic" if label == "hard_stochastic" else e.policy_mode
                todo.setdefault((scheme, seed), []).append((label, set_name, n, mode))
        if not train_todo and not todo:
            self.say(f"{step}: done before, reused")
            return summary
        eps = self.cfg.train.episodes
        bar = tqdm(total=eps * len(train_todo) + sum(j[2] for v in todo.values() for j in v),
                   desc=f"{step} ({len(train_todo)} runs, {len(todo)} agents)", unit="ep",
                   disable=not self.progress, dynamic_ncols=True)
        t0 = time.perf_counter()
        busy = 0.0
        config = self.cfg.to_dict()
        tested = 0

        def submit_test(ex, agent: tuple[str, int]) -> None:
            model = Path(self._model(*agent))
            ex.submit(("test", *agent), _evaluate_agent, config, model.name, model.read_bytes(),
                      todo[agent])

        with self._executor() as ex:
            # FIFO: the trainings first, then the tests of the agents trained already
            for scheme, seed in train_todo:
                self._submit_run(ex, ("train", scheme, seed), scheme, seed, chosen[scheme])
            for agent in todo:
                if agent not in train_todo:
                    submit_test(ex, agent)
            left = {("train", *a) for a in train_todo} | {("test", *a) for a in todo}
            while left:
                for outcome in ex.wait(timeout=2.0):
                    left.discard(outcome.key)
                    kind, agent = outcome.key[0], outcome.key[1:]
                    if not outcome.ok:
                        bar.close()
                        what = "training" if kind == "train" else "testing"
                        raise RuntimeError(f"{what} {agent} failed:\n{outcome.value}")
                    if kind == "train":
                        busy += self._take_run(outcome)
                        if agent in todo:
                            submit_test(ex, agent)
                        continue
                    busy += float(outcome.value.get("busy_seconds") or 0.0)
                    scheme, seed = agent
                    fp = outcome.value.get("fingerprint")
                    self._check_test_fingerprint(fp, prints, f"the test of {scheme} seed {seed}")
                    out = layout.eval_dir(scheme, seed)
                    out.mkdir(parents=True, exist_ok=True)
                    labels = {}
                    for label, set_name, _n, mode in todo[agent]:
                        results = outcome.value["results"][label]
                        write_csv(results, out / f"{label}.csv")
                        labels[label] = {"set": set_name, "mode": mode,
                                         **summarize(results, self.family)}
                    summary = summary.with_agent(scheme, seed, labels)
                    # after each agent: a kill loses the agents in flight at most
                    prints.setdefault(scheme, {})[str(seed)] = fp
                    write_json_atomic(prints_path, prints)
                    layout.write_eval_summary(summary)
                    tested += sum(j[2] for j in todo[agent])
                bar.n = tested + self._episodes_done(train_todo)
                bar.refresh()
        bar.close()
        self._timing(step, time.perf_counter() - t0, busy)
        return summary

    def primary_scores(self) -> tuple[tuple[str, str], dict, dict] | None:
        """The primary comparison's two schemes and their run scores by seed (the hard
        test episodes' mean of ``study.score``, ``eval/summary.json``); None without a
        primary comparison."""
        pair = self.cfg.study.primary_comparison()
        summary = self.layout.read_eval_summary() if pair is not None else None
        if summary is None:
            return None

        def scores(scheme: str) -> dict[int, float]:
            return {sd: float(sets["hard"][self.cfg.score.key])
                    for sd, sets in summary.agents.get(scheme, {}).items() if "hard" in sets}
        return pair, scores(pair[0]), scores(pair[1])

    def next_round(self) -> tuple[int, ...] | None:
        """The seeds of the final comparison's next round, or None when it stops: the primary
        comparison, tested by the group-sequential rule (:func:`bocurriculum.stats.
        sequential_compare`) on the rounds so far, is resolved, or the cap is reached (or the
        study has one round). Depends only on the test results, so a resumed study takes the
        same rounds."""
        from bocurriculum.stats import sequential_compare

        rounds = self.cfg.final_rounds()
        found = self.primary_scores() if len(rounds) > 1 else None
        if found is None:
            return None
        (a, b), sa, sb = found
        plan = self.cfg.seed_plan()
        res = sequential_compare(sa, sb, rounds, seed_order=plan.reserve,
                                 estimand=self.cfg.study.estimand,
                                 spending=self.cfg.study.spending)
        last = res.looks[-1] if res.looks else None
        if res.stopped != "waiting":
            self.say(f"final comparison: {a} - {b} {res.verdict} after {last.n} paired seeds "
                     f"({'resolved' if res.stopped == 'resolved' else 'the cap reached'})")
            return None
        if res.next_round is None or res.next_round <= len(self.final_seeds):
            return None  # this round's seeds are not all tested (a failure said so already)
        self.say(f"final comparison: {a} - {b} not resolved at {last.n if last else 0} "
                 f"paired seeds: round {self.round + 1} with {res.next_round}")
        return plan.reserve[: res.next_round]

    def video(self, max_frames: int = 250) -> Path | None:
        """A GIF of the BO agent (the first final seed) on a hard test track
        (:func:`~bocurriculum.evaluation.video.record_video`); None without a BO agent,
        with ``eval.video`` off, or when the env cannot render (the study said why when it
        opened: :attr:`video_skipped`)."""
        path = self.layout.video
        if path.exists() or not self.wants_video() or self.video_skipped:
            return path if path.exists() else None
        from bocurriculum.evaluation.video import record_video

        model = self._model("bo", self.cfg.seed_plan().final[0])
        policy = ModelPolicy(path=model, mode=self.cfg.eval.policy_mode)
        return record_video(policy, self.video_spec(), path, self.cfg.env.kwargs(),
                            self.family, max_frames=max_frames)
