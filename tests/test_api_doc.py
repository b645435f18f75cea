"""docs/api.md: every Python block runs, in order, in one namespace (a fresh directory)."""

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.DOTALL)


@pytest.mark.slow
def test_every_example_of_the_api_page_runs(tmp_path, monkeypatch, capsys):
    code = blocks()
    assert len(code) >= 6, "docs/api.md lost its examples"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "api_doc"}
    for i, block in enumerate(code):
        try:
            exec(compile(block, f"docs/api.md block {i + 1}", "exec"), namespace)  # noqa: S102 - the page's own examples
        except Exception as err:  # pragma: no cover - the message is the point
            raise AssertionError(f"docs/api.md block {i + 1} fails: {err!r}\n{block}") from err
    said = capsys.readouterr().out
    assert "search.space must be one of" in said
    assert "not resolved" in said
    assert namespace["counter"].calls > 0  # the user's callback was called by train
    assert "manual/seed_01 True" in said  # MLflow got every episode of the tracked run
    assert (tmp_path / "api-run" / "tb").is_dir()  # the TensorBoard logs the page points to
    assert (tmp_path / "api-study" / "report.md").exists()


def test_train_refuses_a_callback_that_is_not_an_sb3_callback(tmp_path):
    import pytest

    from bocurriculum.config import load_config
    from bocurriculum.families import get_setting
    from bocurriculum.training import train

    cfg = load_config("smoke")
    with pytest.raises(TypeError, match=r"callbacks\[0\] must be a stable_baselines3 "
                                        "BaseCallback; got function"):
        train(cfg, get_setting("both").manual_curriculum(cfg.train.episodes), tmp_path / "r",
              progress=False, callbacks=[lambda *a: True])
    assert not (tmp_path / "r").exists()  # refused before anything was written
