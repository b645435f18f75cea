"""Portable numerics and fingerprints (bocurriculum.numerics): the pins, the comparisons, and
the refusals of results computed under another fingerprint. The golden run
(tests/test_golden.py) checks the numbers themselves."""

import json
import os

import pytest

from bocurriculum import numerics
from bocurriculum.config import load_config
from bocurriculum.errors import ConfigError, ResumeError


@pytest.fixture
def restore_env():
    saved, state = dict(os.environ), dict(numerics._state)
    yield
    os.environ.clear()
    os.environ.update(saved)
    numerics._state.update(state)  # a mode switch marks the loaded libraries late


def test_portable_mode_forces_its_pins_over_the_callers_values(restore_env):
    os.environ["ATEN_CPU_CAPABILITY"] = "default"
    os.environ["MKL_CBWR"] = "AUTO"
    numerics.apply("portable")
    assert {k: os.environ[k] for k in numerics.PORTABLE_ENV} == numerics.PORTABLE_ENV
    numerics.apply("native")
    assert not any(os.environ.get(k) == v for k, v in numerics.PORTABLE_ENV.items())
    assert os.environ[numerics.ENV_VAR] == "native"


def test_an_unknown_mode_is_refused_naming_the_variable(restore_env):
    os.environ[numerics.ENV_VAR] = "fast"
    with pytest.raises(ConfigError, match="BOCURRICULUM_NUMERICS.*'fast'"):
        numerics.current_mode()


def test_this_process_fingerprint_is_portable_with_the_pins_in_effect():
    import torch

    numerics.configure_torch("portable")
    fp = numerics.fingerprint()
    assert fp["numerics"] == "portable", fp  # conftest imports bocurriculum first
    assert fp["cpu_capability"] == torch.backends.cpu.get_cpu_capability() == "AVX2"
    assert fp["mkldnn"] is False and fp["torch_threads"] == 1
    assert set(fp["versions"]) == set(numerics.VERSIONED)
    assert "cpu" not in fp  # the CPU model is compared in native mode only


def test_differences_name_each_field_and_skip_machine_details():
    a = {"numerics": "portable", "versions": {"torch": "2.13.0", "numpy": "2.4.6"},
         "machine": {"cpu": "AMD EPYC"}}
    b = {"numerics": "native", "versions": {"torch": "2.14.0", "numpy": "2.4.6"},
         "machine": {"cpu": "Intel Xeon"}}
    assert numerics.differences(a, b) == ["numerics: portable != native",
                                          "versions.torch: 2.13.0 != 2.14.0"]
    assert numerics.differences(a, {**a, "machine": {"cpu": "other"}}) == []
    assert numerics.differences({}, b) == []  # results from before fingerprints


def test_portable_mode_refuses_more_torch_threads_naming_both_fields():
    with pytest.raises(ConfigError, match=r"train.torch_threads must be 1 .*numerics"):
        load_config("smoke", overrides={"train": {"torch_threads": 2}})
    cfg = load_config("smoke", overrides={"train": {"torch_threads": 2, "numerics": "native"}})
    assert cfg.train.torch_threads == 2
    with pytest.raises(ConfigError, match="train.numerics must be one of"):
        load_config("smoke", overrides={"train": {"numerics": "fast"}})


def _fake(path, field="torch", value="0.0.1"):
    data = json.loads(path.read_text())
    fp = data.get("fingerprint", data)
    fp["versions"][field] = value
    path.write_text(json.dumps(data))


def test_a_study_resumed_under_another_fingerprint_is_refused_in_one_line(tmp_path,
                                                                          restore_env):
    from bocurriculum.study import Study

    def study():
        s = Study(load_config("smoke"), tmp_path, progress=False)
        s.open()
        return s

    study().check_numerics()  # what the study's first executor does before any training
    stored = json.loads((tmp_path / "study.json").read_text())["fingerprint"]
    assert stored["numerics"] == "portable"
    _fake(tmp_path / "study.json")
    with pytest.raises(ResumeError) as err:
        study()._executor()
    assert "versions.torch: 0.0.1 != " in str(err.value) and "\n" not in str(err.value)
    os.environ[numerics.ALLOW_VAR] = "1"
    assert study().check_numerics()["numerics"] == "portable"  # told to go on


def test_a_training_run_resumed_under_another_fingerprint_is_refused(tmp_path):
    from bocurriculum.curriculum import Curriculum
    from bocurriculum.training import train

    cfg = load_config("smoke", overrides={"train": {"episodes": 4}})
    cur = Curriculum.constant({"turn_rate": 0.31, "obstacle_prob": 0.05}, 4)
    res = train(cfg, cur, tmp_path / "run", progress=False)
    assert res.fingerprint["numerics"] == "portable"
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["fingerprint"] == res.fingerprint
    (tmp_path / "run" / "summary.json").unlink()  # as if killed before the end
    _fake(tmp_path / "run" / "fingerprint.json", "numpy")
    with pytest.raises(ResumeError, match="versions.numpy: 0.0.1"):
        train(cfg, cur, tmp_path / "run", progress=False)


def test_libraries_imported_under_inherited_pins_are_not_late():
    import subprocess
    import sys

    env = {**os.environ, **numerics.PORTABLE_ENV}
    code = ("import numpy, torch, bocurriculum.numerics as n; n.configure_torch('portable'); "
            "print(n.fingerprint()['numerics'])")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[-1] == "portable"  # as a Ray worker started with the pins in its environment
    bare = {k: v for k, v in os.environ.items() if k not in numerics.PORTABLE_ENV}
    out = subprocess.run([sys.executable, "-c", code], env=bare, capture_output=True,
                         text=True, check=True).stdout.split()
    assert out[-1] == "portable-late"  # imported before the pins: reported as such
