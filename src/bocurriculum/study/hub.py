"""Share one trained agent of a study on the Hugging Face Hub: its model, its curriculum and
a model card with its test results.

:func:`stage` writes the repository's files into a local folder (nothing leaves the
machine); :func:`push` uploads such a folder with ``huggingface_hub`` (``pip install
"bocurriculum[hub]"``; the token from ``HF_TOKEN`` or ``huggingface-cli login``). The files
follow the layout of ``huggingface_sb3`` (the SB3 model as ``NAME.zip``, a model card whose
metadata carries ``library_name: stable-baselines3`` and a ``mean_reward`` result), so
``huggingface_sb3.load_from_hub(repo_id, "NAME.zip")`` and the Hub's RL leaderboards read it.
``huggingface_sb3`` itself is not used: its last release (3.0, 2023) pins
``huggingface-hub~=0.8`` (below 1.0), and its ``package_to_hub`` evaluates the agent again
on an env it builds by Gymnasium id, which a family's parametrised envs are not; the card
here reports the study's own paired test episodes instead.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

from bocurriculum.artefacts import StudyLayout
from bocurriculum.errors import ConfigError, MissingExtraError, OutputError
from bocurriculum.utils import write_json_atomic, write_text_atomic

_REPO_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[A-Za-z0-9][\w.-]*$")


def _hub():
    try:
        import huggingface_hub
    except ImportError as err:
        raise MissingExtraError("the Hugging Face Hub upload needs huggingface_hub: pip install "
                                "\"bocurriculum[hub]\"") from err
    return huggingface_hub


def _check_repo_id(repo_id: str) -> None:
    if not isinstance(repo_id, str) or not _REPO_ID.match(repo_id):
        raise ConfigError(f"--repo-id must be 'owner/name' (letters, digits, '-', '_', '.'); "
                          f"got {repo_id!r}")


def stage(study_dir: str | Path, run: str, folder: str | Path, repo_id: str) -> Path:
    """Write the Hub repository of the agent ``run`` (``SCHEME/seed_NN`` under
    ``study_dir/runs``) into ``folder``: ``NAME.zip`` (the model the study tested),
    ``curriculum.json``, ``config.json`` (the run's), ``results.json`` (its test results),
    ``episodes.csv`` (its training log), a GIF where the study recorded this agent, and a
    ``README.md`` model card. Returns ``folder``.

    Raises:
        ConfigError: for a run the study does not hold, unfinished or untested, or a bad
            ``repo_id``.
    """
    _check_repo_id(repo_id)
    from bocurriculum.training import TrainResult

    study_dir, folder = Path(study_dir), Path(folder)
    layout = StudyLayout(study_dir)
    run_dir = layout.runs / run
    if not (run_dir / "summary.json").exists():
        held = sorted(str(p.parent.relative_to(layout.runs))
                      for p in layout.run_summaries() if p.is_relative_to(layout.runs))
        raise ConfigError(f"--run {run!r}: {study_dir} holds no finished run there; finished "
                          f"runs: {held or 'none'}")
    scheme, _, seed_dir = run.partition("/")
    seed = int(seed_dir.removeprefix("seed_"))
    summary = TrainResult.load(run_dir, layout.format_of("run_summary"))
    config = json.loads((run_dir / "config.json").read_text())
    evaluated = layout.read_eval_summary()
    tests = dict(evaluated.labels(scheme, seed)) if evaluated is not None else {}
    if "hard" not in tests:
        raise ConfigError(f"--run {run!r}: the study has not tested this agent yet (no "
                          f"{scheme} seed {seed} in {layout.eval_summary}); share it once its "
                          "study has finished")
    meta = layout.read_meta()
    which = (meta.config if meta is not None else {}).get("eval", {}).get("model", "final")
    model = run_dir / f"model_{which}.zip"
    family = (config["study"].get("env") or {}).get("family", "carracing")
    name = f"ppo-{family}-{scheme}-seed{seed}".replace("/", "-").replace(":", "-")

    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, folder / f"{name}.zip")
    for file in ("curriculum.json", "config.json", "episodes.csv"):
        shutil.copyfile(run_dir / file, folder / file)
    gif = layout.video_of(scheme)
    if gif.exists() and seed == min(layout.run_seeds(scheme)):
        shutil.copyfile(gif, folder / "replay.gif")
    write_json_atomic(folder / "results.json", {"scheme": scheme, "seed": seed,
                                                "model": which, "tests": tests})
    write_text_atomic(folder / "README.md", _card(repo_id, name, scheme, seed, family, which,
                                                  summary, tests, (folder / "replay.gif").exists()))
    return folder


def _card(repo_id, name, scheme, seed, family, which, summary, tests, gif) -> str:
    hub = _hub()
    hard = tests["hard"]
    result = hub.metadata_eval_result(
        model_pretty_name=name, task_pretty_name="reinforcement-learning",
        task_id="reinforcement-learning", metrics_pretty_name="mean_reward",
        metrics_id="mean_reward",
        metrics_value=f"{hard['return_mean']:.2f} +/- {hard.get('return_std', 0.0):.2f}",
        dataset_pretty_name=f"{family} (hard test set)", dataset_id=family)
    metadata = {"library_name": "stable-baselines3",
                "tags": ["reinforcement-learning", "stable-baselines3",
                         "deep-reinforcement-learning", "curriculum-learning", "bocurriculum",
                         family], **result}
    stages = summary.curriculum["stages"]
    rows = "\n".join(f"| {i} | {s.get('start', 0)} | "
                     f"{', '.join(f'{k} = {v:g}' for k, v in s['params'].items())} |"
                     for i, s in enumerate(stages))
    sets = "\n".join(f"| {k} | {v['episodes']} | {v['return_mean']:.1f} | "
                     f"{v.get('return_std', 0.0):.1f} |"
                     for k, v in tests.items() if isinstance(v, dict) and "return_mean" in v)
    body = f"""
# {name}

A PPO agent (Stable-Baselines3) trained by bocurriculum under the **{scheme}** curriculum, training seed {seed}, on the `{family}` environment family;
the model the study tested (`model_{which}`), {summary.timesteps:,} timesteps,
{summary.episodes:,} episodes.

## Curriculum

| stage | starts at ({summary.curriculum.get('unit', 'episodes')}) | parameters |
|---|---|---|
{rows}

## Test results (the study's test episodes, fixed and paired across its agents)

| set | episodes | mean return | sd |
|---|---|---|---|
{sets}

{"![replay](replay.gif)" if gif else ""}

## Usage

```python
from huggingface_hub import hf_hub_download
from stable_baselines3 import PPO

model = PPO.load(hf_hub_download("{repo_id}", "{name}.zip"))
```

The environment is bocurriculum's `{family}` family (`pip install bocurriculum`); each
stage's parameters are in `curriculum.json`, the run's whole configuration in `config.json`.
"""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "README.md"
        path.write_text(body)
        hub.metadata_save(path, metadata)  # the YAML header, as the Hub reads it
        return path.read_text()


def push(folder: str | Path, repo_id: str, private: bool = False,
         message: str = "Upload a bocurriculum agent") -> str:
    """Upload ``folder`` (from :func:`stage`) to the model repository ``repo_id`` (created if
    missing); returns its URL.

    Raises:
        OutputError: in one line, when the Hub refuses or cannot be reached (offline mode,
            no token, no network).
    """
    _check_repo_id(repo_id)
    hub = _hub()
    try:
        api = hub.HfApi()
        api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        api.upload_folder(repo_id=repo_id, folder_path=str(folder), repo_type="model",
                          commit_message=message)
    except Exception as err:  # noqa: BLE001 - network, token, offline mode: one line
        raise OutputError(f"uploading {folder} to the Hugging Face Hub ({repo_id}) failed: "
                          f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
                          "; the staged files are kept there (check HF_TOKEN or "
                          "`huggingface-cli login`, and that HF_HUB_OFFLINE is unset)") from None
    return f"https://huggingface.co/{repo_id}"
