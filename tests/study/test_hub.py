"""Staging an agent for the Hugging Face Hub (bocurriculum.study.hub): the errors that need
no study. The staging of a real study's agent, and its refused upload offline, are in
test_pipeline.py (on its smoke study)."""

import pytest

from bocurriculum.cli import main
from bocurriculum.errors import ConfigError
from bocurriculum.study.hub import push, stage


@pytest.mark.parametrize("repo_id", ["noslash", "a/b/c", "/name", "owner/", "own er/x"])
def test_a_repo_id_must_be_owner_slash_name(repo_id, tmp_path):
    with pytest.raises(ConfigError, match="--repo-id must be 'owner/name'"):
        stage(tmp_path, "bo/seed_00", tmp_path / "hub", repo_id)
    with pytest.raises(ConfigError, match="--repo-id must be 'owner/name'"):
        push(tmp_path, repo_id)


def test_a_run_the_study_does_not_hold_is_refused_naming_those_it_holds(tmp_path, capsys):
    (tmp_path / "runs" / "default" / "seed_03").mkdir(parents=True)
    (tmp_path / "runs" / "default" / "seed_03" / "summary.json").write_text("{}")
    with pytest.raises(ConfigError, match=r"--run 'bo/seed_03': .* finished runs: "
                                          r"\['default/seed_03'\]"):
        stage(tmp_path, "bo/seed_03", tmp_path / "hub", "me/agent")
    assert main(["push-to-hub", str(tmp_path), "--run", "bo/seed_03", "--repo-id", "me/agent",
                 "--no-upload"]) == 2
    assert "holds no finished run there" in capsys.readouterr().err
