"""The command line: parses, validates, calls the package. ``bocurriculum --help`` lists the
commands; each has its own ``--help``.

:func:`main` pins the numerics first of all (:mod:`bocurriculum.numerics`), so this module
imports nothing at its top that loads NumPy, torch or Numba (``tests/test_numerics.py``
checks): the rest is imported where a command needs it."""

from __future__ import annotations

import argparse
import datetime as dt
import json
import sys
import traceback
from pathlib import Path

from bocurriculum.errors import BocurriculumError, ConfigError, MissingExtraError
from bocurriculum.schemes import SCHEME_NAMES, SCHEMES
from bocurriculum.utils import check_writable_dir, read_json

#: The schemes ``bocurriculum train --scheme`` trains (the ones that need no search).
FIXED_SCHEMES = tuple(n for n, s in SCHEMES.items() if not s.searched)

SETTINGS_HELP = ("curriculum setting of the env family; CarRacing's: both (kappa and p rise "
                 "together) and the appendix's kappa-only and p-only ones (the paper's), harder "
                 "(both, extended to kappa 0.9 and p 0.2); `bocurriculum presets show` and "
                 "docs/api.md list them")
FAMILY_HELP = ("env family: carracing (default), lunar-lander, or MODULE:ATTR, an EnvFamily in "
               "an importable module (see docs/api.md); default: the preset's or --config's")


def _common(p: argparse.ArgumentParser, out_required: bool = False) -> None:
    from bocurriculum.config import PRESETS

    p.add_argument("--family", metavar="NAME", help=FAMILY_HELP)
    p.add_argument("--setting",
                   help=SETTINGS_HELP + " (default: the preset's or --config's, else the "
                        "family's first)")
    p.add_argument("--preset", default="quick", choices=list(PRESETS),
                   help="configuration preset: smoke (seconds, for tests), quick (2-core laptop, "
                        "about an hour for the whole study), benchmark (every scheme at the quick "
                        "budget), pixels (the paper's pixel observation, the whole study "
                        "overnight on 2 cores), paper (full size, GPUs or a cluster); default: "
                        "quick")
    p.add_argument("--config", metavar="FILE", help="TOML file overriding any preset field, e.g. "
                   "'[train]\\nepisodes = 400' (see `bocurriculum presets show quick`)")
    p.add_argument("--out", metavar="DIR", required=out_required,
                   help="output directory; rerunning with the same one resumes")
    p.add_argument("--seed", type=int, help="training seed (default: the preset's, 0)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   dest="settings",
                   help="override one config field, validated like the config file "
                        "(repeatable; the value is TOML: --set train.episodes=600 --set "
                        "'study.schemes=[\"default\",\"hard\"]'); applied after --config")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--allow-mixed-fingerprints", action="store_true",
                   help="resume even where earlier results were computed under another "
                        "numerics fingerprint (other library versions, CPU code paths or "
                        "numerics mode), mixing their numbers")


def _debug_arg(p: argparse.ArgumentParser, top: bool = False) -> None:
    # On the main parser and on every command, so it may come before or after the command.
    p.add_argument("--debug", action="store_true", default=False if top else argparse.SUPPRESS,
                   help="on an error, show the Python traceback")


def _check_executor(cfg) -> None:
    """Ray installed and its address answering, before any work starts."""
    s = cfg.search
    if s.executor != "ray":
        return
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise MissingExtraError(
            "executor 'ray' needs Ray, an optional extra that is not installed: run "
            "pip install -e \".[ray]\" in the repository (or pip install \"bocurriculum[ray]\"), "
            "or use --executor local"
        )
    if s.ray_address and s.ray_address != "auto":
        from bocurriculum.executors.ray import check_address

        check_address(s.ray_address)


def _check_study_dir(out: Path) -> None:
    """The files a rerun reads from a study directory, before any work starts: a damaged one
    fails now, with its name and what to do, and nothing is rewritten."""
    check_writable_dir(out, "--out directory")
    if not out.is_dir():
        return
    from bocurriculum.artefacts import StudyLayout
    from bocurriculum.training.run import check_run_dir

    layout = StudyLayout(out)
    layout.check()  # study.json, the picks, the test summary: read through their classes
    for run_dir in layout.run_dirs() + layout.trial_run_dirs():
        check_run_dir(run_dir)
    if layout.journal.exists() and not layout.best.exists():
        from bocurriculum.search.journal import Journal

        Journal(layout.journal).close()


def _executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--parallel", type=int, metavar="K",
                   help="trials (and baseline runs) at once (default: the preset's)")
    p.add_argument("--executor", choices=["local", "ray"],
                   help="where trials run: local worker processes or Ray tasks (default: local)")
    p.add_argument("--ray-address", metavar="ADDR",
                   help="Ray cluster to join ('auto' = the one started on this node); "
                        "without it a local Ray starts")


def _load(args) -> object:
    from bocurriculum.config import load_config

    overrides: dict = {} if args.setting is None else {"setting": args.setting}
    if getattr(args, "family", None) is not None:
        overrides["env"] = {"family": args.family}
    if getattr(args, "seed", None) is not None:
        overrides["train"] = {"seed": args.seed}
    search = {}
    for key, name in (("parallel", "parallel"), ("executor", "executor"),
                      ("ray_address", "ray_address")):
        value = getattr(args, key, None)
        if value is not None:
            search[name] = value
    if search:
        overrides["search"] = search
    schemes = getattr(args, "schemes", None)
    if schemes is not None:
        overrides["study"] = {"schemes": [x.strip() for x in schemes.split(",") if x.strip()]}
    if getattr(args, "reference", None) is not None:
        overrides.setdefault("study", {})["reference"] = args.reference
    for item in getattr(args, "settings", None) or []:
        _merge_set(overrides, item)
    cfg = load_config(args.preset, args.config, overrides)
    _numerics_mode(cfg, args)
    return cfg


def _merge_set(overrides: dict, item: str) -> None:
    """One ``--set section.key=value`` into ``overrides`` (the value read as TOML, else as a
    string); the config's own validation checks the key and the value."""
    from bocurriculum.config import tomllib  # tomli before Python 3.11

    key, sep, raw = item.partition("=")
    parts = key.strip().split(".")
    if not sep or not all(parts) or len(parts) > 2:
        raise ConfigError(f"--set expects SECTION.KEY=VALUE (or KEY=VALUE for a top-level "
                          f"field such as setting), e.g. train.episodes=600; got {item!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word: a string (--set search.executor=ray)
    node = overrides
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--set {item!r}: {part!r} is not a config section")
    node[parts[-1]] = value


def _numerics_mode(cfg, args) -> None:
    """The process's numerics as the config asks (bocurriculum.numerics): where this process
    started in the other mode, the command restarts itself in the config's (the pins must
    precede NumPy's and torch's import); called with ``main(argv)`` from Python, the mode
    is set for the workers only."""
    import os

    from bocurriculum import numerics

    if getattr(args, "allow_mixed_fingerprints", False):
        os.environ[numerics.ALLOW_VAR] = "1"
    mode = cfg.train.numerics
    if mode == numerics.current_mode():
        return
    numerics.apply(mode)
    if getattr(args, "_argv", None) is None:  # the console script: restart in the new mode
        sys.stdout.flush()
        sys.stderr.flush()
        os.execv(sys.executable, [sys.executable, "-m", "bocurriculum", *sys.argv[1:]])


def cmd_run(args) -> int:
    from bocurriculum.study import Study, run_study
    from bocurriculum.study.estimate import describe_plan

    cfg = _load(args)
    out = Path(args.out or f"runs/{dt.date.today():%Y-%m-%d}-{cfg.setting}-{cfg.preset}")
    Study(cfg, out).validate()  # budget, setting and extras: before anything is written
    if args.dry_run:
        print(describe_plan(cfg, out, remeasure=args.remeasure))
        print("dry run: nothing was trained or written")
        return 0
    _check_study_dir(out)
    _check_executor(cfg)
    if not args.quiet:
        print(describe_plan(cfg, out, remeasure=args.remeasure))
    report = run_study(cfg, out, progress=not args.quiet, validated=True)
    print(f"report: {report}")
    return 0


def cmd_train(args) -> int:
    from bocurriculum.study.schemes import curriculum_lr, scheme_curriculum
    from bocurriculum.training import train

    cfg = _load(args)
    if args.scheme == "curriculum":
        if not args.changepoints:
            raise BocurriculumError("--scheme curriculum needs --changepoints T1 T2 T3")
        cur = cfg.setting_obj.curriculum(args.changepoints, cfg.train.episodes)
        lr = curriculum_lr(cfg)
    else:
        if args.changepoints:
            raise BocurriculumError(f"--changepoints is for --scheme curriculum; --scheme "
                                    f"{args.scheme} has its own curriculum")
        cur, lr = scheme_curriculum(cfg, args.scheme)
    cfg.family.probe([s.params for s in cur.stages], cfg.env.kwargs())  # fails before work
    out = args.out or f"runs/train-{args.scheme}-{cfg.setting}-{cfg.preset}"
    check_writable_dir(out, "--out directory")
    if Path(out).is_dir():
        from bocurriculum.training.run import check_run_dir

        check_run_dir(out)
    if not args.quiet:
        print(f"training {args.scheme} ({cfg.preset}, {cfg.total_timesteps} timesteps) into {out}")
        print(cur)
    res = train(cfg, cur, out, learning_rate=lr, scheme=args.scheme, progress=not args.quiet)
    print(json.dumps({"run_dir": res.run_dir, "episodes": res.episodes,
                      "best_validation": res.best_validation,
                      "wall_seconds": res.wall_seconds}, indent=2))
    return 0


def cmd_evaluate(args) -> int:
    from bocurriculum.config import EnvConfig, load_config
    from bocurriculum.evaluation import episode_specs, evaluate, summarize, write_csv
    from bocurriculum.training import ModelPolicy
    from bocurriculum.training.policy import check_observation_space, load_model
    from bocurriculum.utils import ensure_dir, write_json_atomic

    model = Path(args.model)
    if not model.exists():
        raise BocurriculumError(f"MODEL {str(model)!r} does not exist; pass a saved SB3 model "
                                "(.zip), e.g. RUN/model_best.zip")
    if not model.is_file() or model.suffix != ".zip":
        raise BocurriculumError(f"MODEL {str(model)!r} is not a saved SB3 model (.zip file)")
    stored = model.parent / "config.json"
    if stored.exists():  # evaluate with the env the model was trained on
        fix = "restore it, or copy the model out of its run directory and pass --preset"
        data = read_json(stored, "the configuration of the run MODEL comes from", fix)
        try:
            env = EnvConfig(**{k: (tuple(v) if isinstance(v, list) else v)
                               for k, v in data["study"]["env"].items()})
        except (KeyError, TypeError, AttributeError) as err:
            raise ConfigError(f"{stored} holds no valid env settings (study.env: {err}); "
                              f"{fix}") from err
        source = f"settings of {stored}"
    else:
        overrides = {"env": {"family": args.family}} if args.family else None
        env = load_config(args.preset, overrides=overrides).env
        source = f"settings of --preset {args.preset}"
    family = env.family_obj
    specs = episode_specs(family.eval_set(args.set), args.episodes, args.split)
    if args.out:
        check_writable_dir(args.out, "--out directory")
    loaded = load_model(model)  # the model must be readable and fit the env before any episode
    probe = family.make(family.defaults, env.kwargs())
    try:
        check_observation_space(loaded, probe.observation_space, str(model), source)
    finally:
        probe.close()
    del loaded
    from tqdm.auto import tqdm

    with tqdm(total=len(specs), desc=f"evaluate {args.set}", unit="ep",
              disable=args.quiet) as bar:
        results = evaluate(specs, ModelPolicy(path=model, mode=args.mode), env.kwargs(),
                           family, workers=args.workers, progress=bar.update)
    summary = summarize(results, family)
    if args.out:
        out = ensure_dir(args.out, "--out directory")
        write_csv(results, out / f"{args.set}_{args.split}.csv")
        write_json_atomic(out / f"{args.set}_{args.split}.json", summary)
    print(json.dumps(summary, indent=2))
    return 0


def cmd_search(args) -> int:
    from bocurriculum.study import Study

    cfg = _load(args)
    out = Path(args.out or f"runs/search-{cfg.setting}-{cfg.preset}")
    _check_study_dir(out)
    _check_executor(cfg)
    study = Study(cfg, out, progress=not args.quiet)
    study.open()
    best = study.search()
    from bocurriculum.report.build import build_report

    build_report(out)
    print(json.dumps(best.to_json(), indent=2))
    return 0


def cmd_report(args) -> int:
    from bocurriculum.artefacts import StudyLayout
    from bocurriculum.report.build import build_report, build_run_figures

    d = Path(args.dir)
    has_study = StudyLayout(d).study_json.exists()
    is_run = not has_study and (d / "episodes.csv").exists()
    if not is_run and not has_study:
        raise BocurriculumError(f"{str(d)!r} is neither a study directory (no study.json) nor "
                                "a training run (no episodes.csv)")
    check_writable_dir(d, "run directory" if is_run else "study directory")
    primary = None
    if args.primary:
        primary = [v.strip() for v in args.primary.split(",")]
        if len(primary) != 2 or primary[0] == primary[1] or not all(
                v in SCHEME_NAMES for v in primary):
            raise ConfigError(f"--primary must name two different schemes A,B from "
                              f"{','.join(SCHEME_NAMES)}; got {args.primary!r}")
    paths = build_run_figures(d) if is_run else build_report(
        d, reference=args.reference, primary=primary, estimand=args.estimand)
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0


def cmd_status(args) -> int:
    from bocurriculum.study.status import format_status, study_status

    print(format_status(study_status(args.dir)))
    return 0


#: The parameter names of an exported study's points, by search space (``search.space``):
#: changepoints t1..tk, or the fractions space's shifted stage ends u1..uk.
_EXPORT_PREFIX = {"changepoints": "t", "fractions": "u"}


def cmd_export_optuna(args) -> int:
    import shlex

    from bocurriculum.search.export import export_optuna

    d = Path(args.dir)
    if not d.is_dir():
        raise ConfigError(f"{str(d)!r} is not a directory; pass a study directory written by "
                          "`bocurriculum run` or `bocurriculum search`")
    from bocurriculum.artefacts import StudyLayout

    layout = StudyLayout(d)
    journal = layout.journal
    if not journal.is_file():
        raise ConfigError(f"{str(d)!r} has no search journal (search/journal.sqlite): its "
                          "search has not started, or it is not a study directory")
    meta = layout.read_meta()  # the space names the points; the journal does not
    node = meta.config.get("search") if meta is not None else None
    space = node.get("space") if isinstance(node, dict) else None
    prefix = _EXPORT_PREFIX.get(space, "t") if isinstance(space, str) else "t"
    name = export_optuna(journal, args.out, args.study_name, param_prefix=prefix, study_dir=d)
    print(f"wrote the search journal's trials to {args.out} as Optuna study {name!r}")
    print(f"view it: optuna-dashboard {shlex.quote(f'sqlite:///{args.out}')}")
    return 0


def cmd_push_to_hub(args) -> int:
    from bocurriculum.study.hub import push, stage

    out = Path(args.dir)
    folder = Path(args.local_dir or out / "hub" / args.run.replace("/", "-"))
    stage(out, args.run, folder, args.repo_id)
    print(f"staged {args.run} of {out} in {folder}")
    if not args.no_upload:
        print(f"uploaded: {push(folder, args.repo_id, private=args.private)}")
    return 0


def cmd_new_family(args) -> int:
    import shlex

    from bocurriculum.families.template import write

    path = write(args.name, args.out, force=args.force)
    print(f"wrote {path}: edit the places marked '# CHANGE:', then try it with")
    print(f"  bocurriculum run --family {shlex.quote(f'{path}:FAMILY')} --preset smoke --out "
          f"runs/{args.name}")
    return 0


def cmd_presets(args) -> int:
    from bocurriculum.config import PRESETS, preset_text

    if args.action == "list":
        print("\n".join(PRESETS))
    else:
        print(preset_text(args.name))
    return 0


def cmd_tracks(args) -> int:
    from bocurriculum.report.carracing import plot_tracks

    path = plot_tracks(args.kappa, args.p, args.seeds, args.out)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bocurriculum",
        description="Curriculum learning for robust RL racing, with curricula found by "
                    "Bayesian optimization.")
    _debug_arg(parser, top=True)
    from bocurriculum import __version__
    from bocurriculum.config import PRESETS

    parser.add_argument("--version", action="version", version=f"bocurriculum {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="the whole study: baselines, BO search, evaluation, report",
                       description="Train the study's schemes (study.schemes or --schemes; "
                                   "the preset's, e.g. PPO-Default, the manual curriculum and "
                                   "BO), search the curriculum of the searched ones, test every "
                                   "scheme's agents on the same test episodes and write "
                                   "report.md/html. Rerun the same command to resume.")
    _common(p)
    _executor_args(p)
    p.add_argument("--schemes", metavar="A,B,...",
                   help="schemes to compare, comma-separated, from " + ",".join(SCHEME_NAMES)
                        + " (default: the preset's; quick: default,manual,bo); without bo no "
                          "search runs")
    p.add_argument("--reference", metavar="SCHEME",
                   help="the scheme the report compares every other one with (default: bo "
                        "when searched, else the first)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the plan and the time estimate, then exit without training "
                        "(the throughput is measured once per machine and configuration, "
                        "then cached)")
    p.add_argument("--remeasure", action="store_true",
                   help="measure the throughput for the time estimate again instead of "
                        "taking the cached rates")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("train", help="one PPO training run",
                       description="Train PPO in the env family's default environment (the "
                                   "setting's first stage), under the setting's manual "
                                   "curriculum, or under a curriculum with given changepoints.")
    p.add_argument("--scheme", choices=[*FIXED_SCHEMES, "curriculum"], default="default",
                   help="a scheme of the final comparison that needs no search (default: the "
                        "setting's first stage throughout; manual: the setting's manual "
                        "changepoints scaled to the budget; ...), or curriculum: the setting's "
                        "stages at --changepoints (default: default)")
    p.add_argument("--changepoints", type=int, nargs="+", metavar="T",
                   help="changepoints in episodes for --scheme curriculum")
    _common(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="evaluate a saved model on an evaluation set",
                       description="Run MODEL on a fixed list of test (or validation) episodes "
                                   "and print the return and the env family's metrics.")
    p.add_argument("model", metavar="MODEL", help="an SB3 model .zip (e.g. RUN/model_best.zip); "
                   "the env settings come from RUN/config.json when present, else --preset")
    p.add_argument("--set", default="hard", help="an evaluation set of the model's env family "
                   "(its eval_sets: the shipped families have easy, hard and the levels "
                   "bucket1..bucket5, CarRacing also the other settings' kappa_*, p_* and x_* "
                   "sets; default: hard)")
    p.add_argument("--episodes", type=int, default=500, help="episodes (default: 500)")
    p.add_argument("--split", default="test", choices=["test", "validation"],
                   help="which seed range (default: test)")
    p.add_argument("--mode", default="mean", choices=["mean", "mode", "stochastic"],
                   help="mean: expected clipped action (default); mode: SB3's deterministic; "
                        "stochastic: seeded samples")
    p.add_argument("--workers", type=int, default=2, help="processes (default: 2)")
    p.add_argument("--preset", default="quick", choices=list(PRESETS),
                   help="env settings when MODEL has no config.json beside it")
    p.add_argument("--family", metavar="NAME",
                   help="env family when MODEL has no config.json beside it (default: the "
                        "preset's, carracing for the shipped presets)")
    p.add_argument("--out", metavar="DIR", help="write per-episode CSV and summary JSON here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("search", help="the BO curriculum search alone",
                       description="Warm-up points, then BO trials, each a full training run; "
                                   "journaled in DIR/search/journal.sqlite, resumable.")
    _common(p)
    _executor_args(p)
    p.set_defaults(func=cmd_search)

    p = sub.add_parser("report", help="rebuild report.md/html and figures from a study dir "
                                      "(or plot a training run's curves)",
                       description="Rebuild report.md, report.html and figures/ of a study "
                                   "directory from what it holds (no training, no evaluation); "
                                   "missing pieces are listed in the report. Given a training "
                                   "run's directory instead, write its training and validation "
                                   "curves to DIR/figures/.")
    p.add_argument("dir", metavar="DIR", help="a study directory written by `bocurriculum run`, "
                                              "or a run directory of `bocurriculum train`")
    p.add_argument("--reference", metavar="SCHEME",
                   help="compare every scheme with this one (default: the study's "
                        "study.reference, else bo, else the first scheme)")
    p.add_argument("--primary", metavar="A,B",
                   help="the primary comparison A - B, judged alone; every other is "
                        "Holm-adjusted (default: the study's study.primary, else bo,manual, "
                        "else the reference against the first other scheme)")
    p.add_argument("--estimand", choices=("median", "mean"),
                   help="what the paired verdicts are about (default: the study's "
                        "study.estimand, else median)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("status", help="where a study stands: steps and runs done, running "
                                      "or left, the best trial so far, time left",
                       description="Read a study directory (and its search journal) without "
                                   "changing anything, also while the study runs, and say "
                                   "which runs are done, running or left, the best search "
                                   "trial so far and an estimate of the training time left.")
    p.add_argument("dir", metavar="DIR", help="a study directory written by `bocurriculum run`")
    p.set_defaults(func=cmd_status)

    p = sub.add_parser("export-optuna", help="write a study's search trials into an Optuna "
                                             "storage, for optuna-dashboard",
                       description="Copy every trial of DIR/search/journal.sqlite (its point, "
                                   "objective, state, phase and per-seed values) into the "
                                   "Optuna RDB storage sqlite:///FILE as one new study, to "
                                   "browse with optuna-dashboard or Optuna's plots. Reads the "
                                   "journal without changing it, also while the study runs; "
                                   "needs the optuna extra (pip install "
                                   "\"bocurriculum[optuna]\").")
    p.add_argument("dir", metavar="DIR", help="a study directory written by `bocurriculum run` "
                                              "or `bocurriculum search`")
    p.add_argument("--out", metavar="FILE.db", required=True,
                   help="the Optuna storage file to write (created if missing; an existing "
                        "Optuna file gets one more study)")
    p.add_argument("--study-name", metavar="NAME",
                   help="the Optuna study's name (default: DIR's name); refused if FILE.db "
                        "already holds a study of that name")
    p.set_defaults(func=cmd_export_optuna)

    p = sub.add_parser("push-to-hub", help="share one trained agent of a study on the Hugging "
                                           "Face Hub, with a model card",
                       description="Stage the agent RUN of study DIR (its tested model, "
                                   "curriculum, config, training log and test results, with a "
                                   "model card in the layout huggingface_sb3 reads) into a "
                                   "folder, then upload it to the model repository REPO_ID "
                                   "(created if missing). Needs the hub extra (pip install "
                                   "\"bocurriculum[hub]\") and a token (HF_TOKEN or "
                                   "`huggingface-cli login`); --no-upload only stages.")
    p.add_argument("dir", metavar="DIR", help="a finished study directory")
    p.add_argument("--run", required=True, metavar="SCHEME/seed_NN",
                   help="the agent, as its directory under DIR/runs (e.g. bo/seed_05)")
    p.add_argument("--repo-id", required=True, metavar="OWNER/NAME",
                   help="the Hub model repository")
    p.add_argument("--local-dir", metavar="PATH",
                   help="where to stage the files (default: DIR/hub/SCHEME-seed_NN)")
    p.add_argument("--no-upload", action="store_true", help="stage the files only")
    p.add_argument("--private", action="store_true", help="create the repository private")
    p.set_defaults(func=cmd_push_to_hub)

    p = sub.add_parser("new-family", help="write a new env family's skeleton file to edit",
                       description="Write NAME_family.py (or --out PATH), a small, complete "
                                   "env family around a tiny env of its own (a point reaching "
                                   "a target, its distance and noise the curriculum's "
                                   "parameters) whose smoke study runs as written: bocurriculum "
                                   "run --family PATH:FAMILY --preset smoke. Edit the places "
                                   "marked '# CHANGE:' for your environment; docs/api.md, "
                                   "\"Bring your own environment\", explains each field.")
    p.add_argument("name", metavar="NAME",
                   help="the family's name, also the file's: a letter followed by letters, "
                        "digits or underscores (e.g. my_env)")
    p.add_argument("--out", metavar="PATH",
                   help="the .py file to write, or a directory to write NAME_family.py in "
                        "(default: ./NAME_family.py)")
    p.add_argument("--force", action="store_true", help="overwrite the file if it exists")
    p.set_defaults(func=cmd_new_family)

    p = sub.add_parser("presets", help="list or show the shipped presets",
                       description="The presets are TOML files shipped in the package; `show` "
                                   "prints one, which you can copy, edit and pass with --config.")
    p.add_argument("action", choices=["list", "show"],
                   help="list: the preset names; show: the TOML of one preset")
    p.add_argument("name", nargs="?", default="quick", help="preset to show (default: quick)")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("tracks", help="render full-map images of sample tracks (Figure 1)",
                       description="Render full-map images of CarRacing tracks (the paper's "
                                   "Figure 1): one row per (turn rate, obstacle probability) "
                                   "pair, one column per track seed, written to one PNG.")
    p.add_argument("--turn-rate", "--kappa", dest="kappa", type=float, nargs="+",
                   default=[0.31, 0.71],
                   help="turn rates kappa, paired with --obstacle-prob (default: 0.31 0.71)")
    p.add_argument("--obstacle-prob", "--p", dest="p", type=float, nargs="+",
                   default=[0.05, 0.13],
                   help="obstacle probabilities p (default: 0.05 0.13)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2],
                   help="track seeds, one column each (default: 0 1 2)")
    p.add_argument("--out", default="tracks.png", help="PNG path (default: tracks.png)")
    p.set_defaults(func=cmd_tracks)
    for command in sub.choices.values():
        _debug_arg(command)
    return parser


def _one_line(err: BaseException) -> str:
    return " ".join(line.strip() for line in str(err).splitlines() if line.strip())


def main(argv: list[str] | None = None) -> int:
    """Run one command. Known errors (bad input, damaged files, missing extras) print one
    ``error:`` line and exit 2; ``--debug`` adds their traceback. Anything else is a bug: its
    traceback is shown, with where to report it, and the exit status is 1.

    The numerics are pinned first of all, before anything imports NumPy or torch
    (:func:`bocurriculum.numerics.apply`, in the mode of ``BOCURRICULUM_NUMERICS``); a config
    asking for the other mode restarts the command in it (:func:`_numerics_mode`)."""
    from bocurriculum import numerics

    try:
        numerics.apply()
    except ConfigError as err:  # BOCURRICULUM_NUMERICS holds no mode
        print(f"error: {_one_line(err)}", file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    args._argv = argv
    try:
        return args.func(args)
    except BocurriculumError as err:
        if args.debug:
            traceback.print_exc()
        print(f"error: {_one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ninterrupted: rerun the same command to resume", file=sys.stderr)
        return 130
    except Exception:
        if args.debug:
            raise
        traceback.print_exc()
        import platform

        from bocurriculum import __version__

        print("error: unexpected error, most likely a bug in bocurriculum: please report it on "
              "the project's issue tracker with the traceback above, the command you ran and "
              f"this line: bocurriculum {__version__}, Python {platform.python_version()}, "
              f"{platform.platform()}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
