"""The smoke preset end to end, with every scheme: the layout it writes, the seeds it uses
(test seeds never reach selection or confirmation), what each scheme trains on, random search,
resume after a kill, and reuse of finished work.

One smoke study serves every test that needs one (module fixture, one to two minutes on two
cores): started by a subprocess that is killed during its search, then resumed here. Its
search objective is :class:`study_seed_recorder.RecordingTrial`, which records every episode
each search and confirmation run evaluates.
"""

import csv
import itertools
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import study_seed_recorder
from study_seed_recorder import RecordingTrial, log_path

from bocurriculum.config import PRESETS, SCHEME_LABELS, SCHEME_NAMES, load_config
from bocurriculum.errors import ConfigError, ResumeError
from bocurriculum.evaluation import episode_specs, evaluate, read_csv, summarize
from bocurriculum.evaluation.sets import SPLIT_SIZE, TEST_SEED_BASE, VALIDATION_SEED_BASE
from bocurriculum.families.carracing import FAMILY as CR
from bocurriculum.families.carracing import SETTING_SETS
from bocurriculum.search.journal import Journal
from bocurriculum.study import Study, run_study
from bocurriculum.study.schemes import scheme_curriculum
from bocurriculum.study.trial import FINAL_EVAL_OFFSET, check_validation_only, validation_specs
from bocurriculum.training import ModelPolicy

pytestmark = pytest.mark.slow  # full studies: make test runs them, make test-fast leaves them out


def _all_schemes() -> list[str]:
    """Every scheme; the Syllabus ones only where the optional extra is installed."""
    import importlib.util

    have = importlib.util.find_spec("syllabus") is not None
    return [n for n in SCHEME_NAMES if have or not n.startswith("syllabus")]


ALL_SCHEMES = _all_schemes()
CFG = load_config("smoke", overrides={"study": {"schemes": ALL_SCHEMES}})
PLAN = CFG.seed_plan()
#: A user's callback, by file reference (tests/training/callback_probe.py): it writes what it
#: saw into its run's directory.
PROBE = f"{Path(__file__).parents[1] / 'training' / 'callback_probe.py'}:SeenEpisodes"
VALIDATION = range(VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + SPLIT_SIZE)


def _done_runs(journal: Path) -> int:
    if not journal.exists():
        return 0
    try:
        with sqlite3.connect(journal) as conn:
            return conn.execute("SELECT COUNT(*) FROM runs WHERE status='done'").fetchone()[0]
    except sqlite3.Error:
        return 0


def _runs(out: Path) -> dict:
    with Journal(out / "search" / "journal.sqlite") as journal:
        return {(r.trial, r.seed): r for r in journal.runs()}


def _stamps(out: Path) -> dict[str, float]:
    """mtime of every file that says a piece of work was done."""
    names = ("summary.json", "model_final.zip", "model_best.zip", "episodes.csv", "*.csv")
    paths = set()
    for sub in ("runs", "search/trials", "eval"):
        for name in names:
            paths |= set((out / sub).rglob(name))
    paths |= {out / "search" / "best.json", out / "eval" / "summary.json", log_path(out)}
    return {str(p.relative_to(out)): os.path.getmtime(p) for p in paths}


def _checkpointed_in_flight(out: Path) -> set[Path]:
    """Search runs that have written a checkpoint and not finished."""
    return {p.parent.parent for p in (out / "search" / "trials").glob("*/seed_*/checkpoint/"
                                                                       "state.json")
            if not (p.parent.parent / "summary.json").exists()}


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    """A smoke study killed during its search (after its first finished run), then resumed
    to the end; returns the directory and what was finished at the kill."""
    out = tmp_path_factory.mktemp("smoke") / "study"
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"import study_seed_recorder as r; r.main({str(out)!r}, {ALL_SCHEMES!r})")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    # Kill once a run has finished and another is in flight past its first checkpoint.
    while time.time() < deadline and (_done_runs(out / "search" / "journal.sqlite") < 1
                                      or not _checkpointed_in_flight(out)):
        assert proc.poll() is None, "the study subprocess stopped before its first trial run"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    time.sleep(1.5)  # its orphaned worker notices the dead driver within 0.5 s and exits
    assert not (out / "search" / "best.json").exists()
    before = {"baselines": {(sc, sd): os.path.getmtime(out / "runs" / sc / f"seed_{sd:02d}" /
                                                       "summary.json")
                            for sc in ("default", "manual") for sd in PLAN.final},
              "runs": {k: r for k, r in _runs(out).items() if r.status == "done"},
              "in_flight": _checkpointed_in_flight(out), "resumed_at": time.time()}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("bocurriculum.study.search_step.CurriculumTrial", RecordingTrial)
        run_study(CFG, out, progress=False, callbacks=[PROBE])  # from the resume on
    return out, before


# ------------------------------------------------------------------------- layout
def test_every_scheme_and_final_seed_has_a_finished_run(study_dir):
    out, _ = study_dir
    picks = {"bo": json.loads((out / "search" / "best.json").read_text())["point"],
             "random": json.loads((out / "search" / "random_best.json").read_text())["point"]}
    assert {d.name for d in (out / "runs").iterdir()} == set(CFG.study.schemes)
    for scheme in CFG.study.schemes:
        seeds = sorted(int(d.name.removeprefix("seed_")) for d in (out / "runs" / scheme).iterdir())
        assert seeds == list(PLAN.final), scheme
        curriculum, lr = scheme_curriculum(CFG, scheme, picks.get(scheme))
        for seed in PLAN.final:
            run = out / "runs" / scheme / f"seed_{seed:02d}"
            summary = json.loads((run / "summary.json").read_text())
            assert summary["seed"] == seed and summary["timesteps"] >= CFG.total_timesteps
            assert summary["curriculum"] == curriculum.to_dict(), (scheme, seed)
            assert summary["learning_rate"] == lr
            assert (run / "model_final.zip").exists() and (run / "model_best.zip").exists()
    for name in ("study.json", "report.md", "report.html", "search/posterior.npz",
                 "eval/bo_hard.gif", "figures/profile.png", "figures/sample_efficiency.png",
                 "figures/search_comparison.png"):
        assert (out / name).exists(), name


def test_every_run_trained_after_the_resume_called_its_own_instance_of_the_callback(study_dir):
    out, before = study_dir
    called, instances = 0, set()
    for summary in sorted(out.rglob("summary.json")):
        run, seen = summary.parent, summary.parent / "callback_seen.json"
        if not (run / "episodes.csv").exists():  # eval/summary.json, not a run's
            continue
        if summary.stat().st_mtime < before["resumed_at"]:  # finished before the kill
            assert not seen.exists(), run
            continue
        got = json.loads(seen.read_text())
        config = json.loads((run / "config.json").read_text())
        assert got["run"]["dir"] == str(run) and got["run"]["seed"] == config["seed"]
        assert got["run"]["scheme"] == config["scheme"]
        with open(run / "episodes.csv") as f:  # the episodes it trained (not those it resumed
            ends = [int(r["timestep"]) for r in csv.DictReader(f)]  # or forked from)
        assert got["episodes"] == sum(t > got["run"]["start"] for t in ends) > 0, run
        called += 1
        instances.add(got["instance"])
    assert called >= 10 and len(instances) == called


def test_an_agent_of_the_study_stages_for_the_hub_and_offline_upload_fails_in_one_line(
        study_dir, tmp_path):
    pytest.importorskip("huggingface_hub")
    from huggingface_hub import metadata_load
    from stable_baselines3 import PPO

    from bocurriculum.study.hub import stage

    out, _ = study_dir
    seed = PLAN.final[0]
    folder = stage(out, f"bo/seed_{seed:02d}", tmp_path / "hub", "me/agent")
    name = f"ppo-carracing-bo-seed{seed}"
    assert {p.name for p in folder.iterdir()} == {
        f"{name}.zip", "README.md", "curriculum.json", "config.json", "results.json",
        "episodes.csv", "replay.gif"}  # the study's video is of this agent (its first seed)
    meta = metadata_load(folder / "README.md")
    tested = json.loads((out / "eval" / "summary.json").read_text())["bo"][str(seed)]["hard"]
    assert meta["library_name"] == "stable-baselines3"
    (metric,) = meta["model-index"][0]["results"][0]["metrics"]
    assert metric["value"] == f"{tested['return_mean']:.2f} +/- {tested['return_std']:.2f}"
    best = json.loads((out / "search" / "best.json").read_text())
    assert json.loads((folder / "curriculum.json").read_text())["stages"] == \
        CFG.search_space.curriculum(best["point"]).to_dict()["stages"]
    PPO.load(folder / f"{name}.zip")  # the tested model, loadable as SB3's
    proc = subprocess.run(  # the whole command, offline: staged, then refused in one line
        [sys.executable, "-m", "bocurriculum", "push-to-hub", str(out), "--run",
         f"bo/seed_{seed:02d}", "--repo-id", "me/agent", "--local-dir", str(folder)],
        capture_output=True, text=True, check=False, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert proc.returncode == 2, proc.stderr
    assert f"staged bo/seed_{seed:02d}" in proc.stdout
    (line,) = proc.stderr.strip().splitlines()
    assert "failed: OfflineModeIsEnabled" in line and "the staged files are kept" in line


def test_study_json_and_the_report_say_how_full_the_training_slots_were(study_dir):
    out, _ = study_dir
    meta = json.loads((out / "study.json").read_text())
    # the searched schemes' runs and every agent's test: one batch on the training slots
    steps = {"baselines", "search", "confirmation", "random search",
             "bo and random runs and evaluation"}
    assert steps == set(meta["busy"]) == set(meta["timings"])
    for step, (used, slots) in meta["busy"].items():
        # the workers' time on the step's runs, within its slot-seconds (rounding aside)
        assert 0 < used <= slots + 0.2, step
        assert slots >= CFG.search.parallel * meta["timings"][step] - 0.2, step
    table = (out / "report.md").read_text().split("Wall-clock time per step")[1]
    assert "Training slots busy" in table.split("\n\n")[1]


def test_journal_trials_use_the_seed_plan_and_confirm_the_top_candidates(study_dir):
    out, _ = study_dir
    s = CFG.search
    with Journal(out / "search" / "journal.sqlite") as journal:
        trials = journal.trials()
    assert [t.status for t in trials] == ["done"] * len(trials)
    phases = [t.phase for t in trials]
    bo_phases = ["warmup"] * s.n_warmup + ["bo"] * s.n_trials + ["confirm"] * s.confirm_top
    assert phases[: len(bo_phases)] == bo_phases  # then random search's
    assert set(phases[len(bo_phases):]) <= {"random", "random-confirm"}
    assert trials[0].seeds == PLAN.first  # the replicated point that measures the noise
    assert all(t.seeds == PLAN.search for t in trials[1:] if "confirm" not in t.phase)
    confirm = [t for t in trials if t.phase == "confirm"]
    assert all(t.seeds == PLAN.confirm for t in confirm)
    for t in trials:  # a trial's objective is the mean of its runs' values
        assert t.objective == pytest.approx(np.mean([r.value for r in t.runs]))
    best = json.loads((out / "search" / "best.json").read_text())
    # the candidates are the GP's top confirm_top, in posterior order
    ranked = best["ranked"]
    assert [r["posterior_mean"] for r in ranked] == sorted(
        (r["posterior_mean"] for r in ranked), reverse=True)
    assert [list(t.point) for t in confirm] == [r["point"] for r in ranked[: s.confirm_top]]
    assert best["recommended"] == ranked[0]
    assert [(c["trial"], c["point"], c["mean"]) for c in best["confirmed"]] == [
        (t.id, list(t.point), t.objective) for t in confirm]


def test_best_is_the_confirmed_point_with_the_highest_confirmed_mean(study_dir):
    out, _ = study_dir
    best = json.loads((out / "search" / "best.json").read_text())
    confirmed = best["confirmed"]
    assert len(confirmed) == CFG.search.confirm_top
    assert best["point"] in [c["point"] for c in confirmed]
    assert best["phase"] == "confirm"
    top = max(c["mean"] for c in confirmed)
    assert best["objective"] == top
    assert next(c for c in confirmed if c["mean"] == top)["trial"] == best["trial"]  # ties: first
    assert "best confirmed mean" in best["rule"]


def test_every_evaluation_csv_exists_on_the_same_test_episodes(study_dir):
    out, _ = study_dir
    jobs = Study(CFG, out).evaluation_jobs()
    assert len(jobs) == len(CFG.study.schemes) * len(PLAN.final) * (3 + 5)  # hard, easy, stoch., 5
    summary = json.loads((out / "eval" / "summary.json").read_text())
    assert set(summary) == set(CFG.study.schemes)
    for scheme, seed, set_name, label, n in jobs:
        path = out / "eval" / scheme / f"seed_{seed:02d}" / f"{label}.csv"
        assert path.exists(), path
        results = read_csv(path, CR)
        # Paired: every (scheme, seed) agent met the very same test episodes.
        assert [r.seed for r in results] == [s.seed for s in episode_specs(CR.eval_set(set_name), n, "test")]
        assert all(TEST_SEED_BASE <= r.seed < TEST_SEED_BASE + SPLIT_SIZE for r in results)
        assert summary[scheme][str(seed)][label]["episodes"] == n
        assert summary[scheme][str(seed)][label]["return_mean"] == pytest.approx(
            summarize(results, CR)["return_mean"])


def test_report_compares_the_schemes_over_the_final_seeds(study_dir):
    out, _ = study_dir
    md = (out / "report.md").read_text()
    section = md[md.index("## Schemes compared over training seeds"):md.index("## Table I")]
    blocks = [b for b in section.split("\n\n") if b.lstrip().startswith("| ")]
    rows = [line for line in blocks[0].splitlines() if line.startswith("| ")][1:]  # no header
    assert [r.split(" | ")[0][2:] for r in rows] == [SCHEME_LABELS[n] for n in CFG.study.schemes]
    for row in rows:  # mean and IQM with their intervals
        assert f" | {len(PLAN.final)} | " in row and row.count("[") == 2, row
    # the paired family: BO - manual primary, BO - PPO-Default Holm-adjusted
    paired = [line for line in blocks[1].splitlines() if line.startswith("| ")][1:]
    others = [n for n in CFG.study.schemes if n not in ("bo", "manual")]
    assert [r.split(" | ")[:2] for r in paired] == [
        ["| BO curriculum − Manual curriculum", "primary"]] + [
        [f"| BO curriculum − {SCHEME_LABELS[n]}", f"Holm-adjusted over {len(others)}"]
        for n in others]
    assert "**Primary comparison**, BO curriculum − Manual curriculum" in section
    assert "not resolved (2 seeds give a distribution-free interval" in section
    for needle in ("Table I", "Table II", "Search and confirmation trials", "confirm"):
        assert needle in md


def test_report_says_whether_the_search_found_a_signal(study_dir):
    out, _ = study_dir
    best = json.loads((out / "search" / "best.json").read_text())
    diag = best["diagnostics"]
    assert {"signal_sd", "seed_sd", "noise_sd", "p_value", "flat", "at_bound", "test",
            "effect_sd_upper", "detectable_sd", "power"} <= set(diag)
    md = (out / "report.md").read_text()
    section = md[md.index("## Did the search find a signal?"):
                 md.index("## Search and confirmation trials")]
    assert diag["test"] == "F"  # every point on the same shared seeds
    if diag["statistic"] is None:  # the smoke budget: every run scored the same
        assert "Every told run scored the same value" in section and "p = 1" in section
    else:
        verdict = (f"No curriculum effect larger than sd {diag['effect_sd_upper']:.3g}"
                   if diag["flat"] else "The search found a signal")
        assert verdict in section and f"{diag['p_value']:.3g}" in section
        assert f"detects an effect of sd {diag['detectable_sd']:.3g} with 80% power" in section
    assert "| GP diagnostic | value |" in section


# ---------------------------------------------------------------- test seeds stay out
def test_check_validation_only_refuses_test_episodes():
    hard = SETTING_SETS[CFG.setting].hard
    check_validation_only(episode_specs(CR.eval_set(hard), 5, "validation"))
    check_validation_only(episode_specs(CR.eval_set(hard), 5, "validation", FINAL_EVAL_OFFSET))
    check_validation_only(episode_specs(CR.eval_set(hard), 1, "validation", SPLIT_SIZE - 1))  # the last one
    for specs in (episode_specs(CR.eval_set(hard), 5, "test"),
                  episode_specs(CR.eval_set(hard), 3, "validation") + episode_specs(CR.eval_set(hard), 1, "test")):
        with pytest.raises(ValueError, match="only score validation episodes"):
            check_validation_only(specs)
    specs = validation_specs(CR.eval_set(hard), 4, FINAL_EVAL_OFFSET)
    assert [s.seed for s in specs] == list(range(VALIDATION_SEED_BASE + FINAL_EVAL_OFFSET,
                                                 VALIDATION_SEED_BASE + FINAL_EVAL_OFFSET + 4))


def test_search_and_confirmation_evaluated_only_validation_episodes(study_dir):
    out, _ = study_dir
    hard = SETTING_SETS[CFG.setting].hard
    periodic = [s.seed for s in episode_specs(CR.eval_set(hard), CFG.train.eval_episodes, "validation")]
    scored = [s.seed for s in validation_specs(CR.eval_set(hard), CFG.search.final_eval_episodes,
                                               FINAL_EVAL_OFFSET)]
    # every attempt of every run, the one killed with the driver too
    log = [json.loads(line) for line in log_path(out).read_text().splitlines()]
    assert log and {e["where"] for e in log} == {"train", "score"}
    assert all(s in VALIDATION for e in log for s in e["episodes"])
    runs = _runs(out)
    assert {(e["trial"], e["seed"]) for e in log} == set(runs)
    for key, run in runs.items():  # the attempt that produced each journal value
        seen = run.metrics["episodes_evaluated"]
        assert [e["episodes"] for e in seen if e["where"] == "score"] == [scored], key
        assert all(e["episodes"] == periodic for e in seen if e["where"] == "train"), key
        assert sum(e["where"] == "train" for e in seen) >= 1


def test_each_journal_value_is_its_models_score_on_validation_episodes(study_dir):
    """Without the recorder: rescoring each run's model on the validation episodes gives the
    value in the journal (and the test episodes give another)."""
    out, _ = study_dir
    hard = SETTING_SETS[CFG.setting].hard
    specs = validation_specs(CR.eval_set(hard), CFG.search.final_eval_episodes, FINAL_EVAL_OFFSET)
    test_specs = episode_specs(CR.eval_set(hard), CFG.search.final_eval_episodes, "test")
    differs = 0
    for (trial, seed), run in _runs(out).items():
        policy = ModelPolicy(path=out / "search" / run.artefacts["model"],
                             mode=CFG.eval.policy_mode)
        value = summarize(evaluate(specs, policy, CFG.env.kwargs(), CR), CR)["return_mean"]
        assert value == pytest.approx(run.value, rel=1e-6, abs=1e-6), (trial, seed)
        test = summarize(evaluate(test_specs, policy, CFG.env.kwargs(), CR), CR)["return_mean"]
        differs += test != pytest.approx(run.value, rel=1e-6, abs=1e-6)
    assert differs > 0


# ------------------------------------------------------------------------- seed plan
@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("search", [{}, {"seeds": 1, "noise_seeds": 4}, {"seeds": 3},
                                    {"confirm_top": 0}])
def test_seed_plan_roles_are_disjoint_and_below_100(preset, search):
    if search.get("confirm_top") == 0 and load_config(preset).search.race_seeds:
        search = {**search, "race_seeds": 0}  # no candidates: nothing to race
    cfg = load_config(preset, overrides={"search": search})
    plan = cfg.seed_plan()
    s = cfg.search
    assert len(plan.search) == s.seeds
    assert len(plan.confirm) == max(s.confirm_seeds, s.race_seeds)  # every race round's
    assert len(plan.final) == cfg.eval.seeds
    assert plan.reserve[:len(plan.final)] == plan.final  # the rounds' seeds follow on
    assert len(plan.first) == (s.noise_seeds if s.seeds == 1 else s.seeds)
    assert set(plan.search) <= set(plan.first)
    roles = [set(plan.first), set(plan.confirm), set(plan.reserve)]
    assert sum(map(len, roles)) == len(set().union(*roles))  # pairwise disjoint
    assert all(0 <= sd < 100 for role in roles for sd in role)
    assert min(plan.first) == cfg.train.seed


def test_seeds_that_would_reach_100_are_refused():
    # smoke: 2 seeds for the first trial, 1 confirmation seed, eval.seeds final seeds
    load_config("smoke", overrides={"train": {"seed": 95}})  # 95..99: just fits
    load_config("smoke", overrides={"eval": {"seeds": 97}})  # 0..99: just fits
    for overrides, names in (({"train": {"seed": 96}}, ("train.seed = 96", "reach 100")),
                             ({"eval": {"seeds": 98}}, ("eval.seeds = 98",)),
                             ({"train": {"seed": 50}, "search": {"seeds": 40,
                                                                 "confirm_seeds": 20}},
                              ("search.seeds = 40", "search.confirm_seeds = 20"))):
        with pytest.raises(ConfigError, match=r"must stay below 100") as err:
            load_config("smoke", overrides=overrides)
        for name in names:  # the message names the keys and their values
            assert name in str(err.value)


# ------------------------------------------------------------------------- resume
def test_resume_after_a_kill_reused_finished_work_and_ran_no_run_twice(study_dir):
    out, before = study_dir
    for (scheme, seed), mtime in before["baselines"].items():
        path = out / "runs" / scheme / f"seed_{seed:02d}" / "summary.json"
        assert os.path.getmtime(path) == mtime, (scheme, seed)
    assert before["runs"], "the kill came before any search run finished"
    runs = _runs(out)
    for key, done in before["runs"].items():  # finished before the kill: untouched
        assert (runs[key].attempts, runs[key].finished, runs[key].value) == (
            done.attempts, done.finished, done.value)
    assert all(r.status == "done" and r.failures == 0 for r in runs.values())
    for key, run in runs.items():
        interrupted = (run.error or "").startswith("interrupted")
        assert run.attempts == 1 + interrupted, (key, run.attempts, run.error)
        summary = json.loads((out / "search" / run.artefacts["run_dir"] / "summary.json")
                             .read_text())
        if not interrupted:  # trained in one go, never resumed from a checkpoint
            assert summary["resumed"] == 0, key


def test_the_run_killed_in_flight_resumed_from_its_checkpoint(study_dir):
    out, before = study_dir
    assert before["in_flight"], "the kill came when no run was past a checkpoint"
    for run_dir in before["in_flight"]:
        summary = json.loads((run_dir / "summary.json").read_text())
        assert summary["resumed"] >= 1, run_dir  # continued from its checkpoint, not redone
    runs = _runs(out)
    interrupted = [r for r in runs.values() if (r.error or "").startswith("interrupted")]
    assert interrupted and all(r.attempts == 2 for r in interrupted)


def test_rerun_of_a_finished_study_retrains_and_reevaluates_nothing(study_dir, capsys):
    out, _ = study_dir
    stamps = _stamps(out)
    runs = _runs(out)
    assert len(stamps) > 50
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("bocurriculum.study.search_step.CurriculumTrial", RecordingTrial)
        run_study(CFG, out, progress=True)
    said = capsys.readouterr().out
    # baselines, search, random search, bo and random runs and evaluation
    assert said.count("done before, reused") == 4
    assert _stamps(out) == stamps  # no run, trial, model, CSV or search result rewritten
    assert _runs(out) == runs  # no attempt started


def test_another_config_is_refused(study_dir):
    out, _ = study_dir
    other = CFG.replace(train={"seed": 5})
    with pytest.raises(ResumeError, match="another configuration"):
        Study(other, out).open()


def test_recorder_module_is_the_one_the_workers_import():
    # the workers unpickle RecordingTrial by module name: it must not be __main__ here
    assert RecordingTrial.__module__ == study_seed_recorder.__name__ == "study_seed_recorder"


def test_a_final_run_on_a_worker_without_the_driver_filesystem_comes_back_whole(tmp_path):
    """A final-comparison run trained in a worker's own directory returns its result files
    as bytes; written into the driver's study directory they make a finished, evaluable run
    there (what ``Study._train_final`` does on a multi-node cluster)."""
    from bocurriculum.executors.files import write_files
    from bocurriculum.study.baselines import _train_scheme
    from bocurriculum.training import TrainResult

    cfg = CFG.replace(train={"episodes": 4, "eval_every": 4, "eval_episodes": 1})
    worker, driver = tmp_path / "worker", tmp_path / "driver"
    seed = cfg.seed_plan().final[0]
    rel = Path("runs") / "default" / f"seed_{seed:02d}"
    out = _train_scheme(cfg.to_dict(), "default", seed, str(worker / rel), None, str(worker))
    assert str(rel / "summary.json") in out["files"] and str(rel / "model_best.zip") in out["files"]
    assert not driver.exists()
    write_files(driver, out["files"])
    study = Study(cfg, driver, progress=False)
    res = TrainResult.load(study.run_dir("default", seed))
    assert res.episodes == 4
    for name in ("episodes.csv", "model_final.zip", "summary.json"):
        assert (driver / rel / name).read_bytes() == (worker / rel / name).read_bytes()
    spec = episode_specs(CR.eval_set(SETTING_SETS[cfg.setting].hard), 1, "test")
    policy = ModelPolicy(path=study._model("default", seed), mode=cfg.eval.policy_mode)
    assert len(evaluate(spec, policy, cfg.env.kwargs(), CR)) == 1


# ------------------------------------------------------------------ what each scheme trains on
def _episodes(out: Path, scheme: str, seed: int) -> list[dict]:
    import csv

    with (out / "runs" / scheme / f"seed_{seed:02d}" / "episodes.csv").open() as f:
        return list(csv.DictReader(f))


def _psi(row: dict) -> tuple[float, float]:
    return round(float(row["turn_rate"]), 6), round(float(row["obstacle_prob"]), 6)


def test_each_scheme_trains_on_the_stage_sequence_it_promises(study_dir):
    """episodes.csv of every fixed scheme: the environments and their order are the ones the
    scheme promises (the searched ones are checked against their picks above)."""
    from bocurriculum.families import get_setting

    out, _ = study_dir
    stages = [(s["turn_rate"], s["obstacle_prob"]) for s in get_setting(CFG.setting).stages]
    manual = get_setting(CFG.setting).manual_curriculum(CFG.train.episodes).changepoints
    for seed in PLAN.final:
        rows = {sc: _episodes(out, sc, seed) for sc in CFG.study.schemes}
        for sc, eps in rows.items():
            assert len(eps) >= CFG.train.episodes, sc
        assert {_psi(r) for r in rows["default"]} == {(0.31, 0.05)}
        assert {_psi(r) for r in rows["hard"]} == {stages[-1]}
        for sc, order in (("manual", stages), ("reverse", stages[::-1])):
            # stage k took effect once k changepoints' episodes had finished; each episode
            # ran on the stage it logs (rows are in finishing order: with parallel envs an
            # episode begun before a switch may finish after one begun after it)
            run = out / "runs" / sc / f"seed_{seed:02d}"
            switches = json.loads((run / "switches.json").read_text())
            assert [(w["stage"], w["episode"]) for w in switches] == list(
                enumerate([0, *manual])), sc
            assert all(_psi(r) == order[int(r["stage"])] for r in rows[sc]), sc
            starts = [int(r["stage"]) for r in rows[sc]]
            assert starts[0] == 0 and starts[-1] == len(order) - 1
            assert all(b >= a - 1 for a, b in itertools.pairwise(starts)), sc
        drawn = [_psi(r) for r in rows["uniform"]]
        assert set(drawn) <= set(stages) and [int(r["stage"]) for r in rows["uniform"]] == [
            stages.index(p) for p in drawn]
        assert drawn != sorted(drawn)  # drawn per episode, not in curriculum order
        box = [_psi(r) for r in rows["uniform-box"]]
        assert len(set(box)) == len(box)  # continuous draws
        for k in (0, 1):
            lo, hi = min(s[k] for s in stages), max(s[k] for s in stages)
            assert all(lo <= p[k] <= hi for p in box)
        for sc in (n for n in CFG.study.schemes if n.startswith("syllabus")):
            for r in rows[sc]:  # the task Syllabus gave is the env the episode ran on
                assert _psi(r) == stages[int(r["stage"])], (sc, r)


def test_random_search_draws_its_own_points_and_confirms_its_top_by_observed_mean(study_dir):
    out, _ = study_dir
    s = CFG.search
    with Journal(out / "search" / "journal.sqlite") as journal:
        warm = journal.trials(phase="warmup")
        rand = journal.trials(phase="random")
        bo_confirm = journal.trials(phase="confirm")
        own_confirm = journal.trials(phase="random-confirm")
    assert len(rand) == s.n_trials and all(t.seeds == PLAN.search for t in rand)
    points = [tuple(t.point) for t in rand]
    assert len(set(points)) == len(points) and not set(points) & {tuple(t.point) for t in warm}
    best = json.loads((out / "search" / "random_best.json").read_text())
    ranked = sorted(warm + rand, key=lambda t: (-t.objective, t.id))
    assert [r["trial"] for r in best["ranked"]] == [t.id for t in ranked]
    top = [list(t.point) for t in ranked[: s.confirm_top]]
    assert [c["point"] for c in best["confirmed"]] == top
    # a candidate the BO confirmation trained with the same seeds is reused, not retrained
    reused = {tuple(t.point) for t in bo_confirm} & {tuple(p) for p in top}
    assert {tuple(t.point) for t in own_confirm} == {tuple(p) for p in top} - reused
    assert all(t.seeds == PLAN.confirm for t in own_confirm)
    assert best["objective"] == max(c["mean"] for c in best["confirmed"])
    assert best["point"] in top
