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


def _bare_env() -> dict[str, str]:
    """This process's environment without the pins and the mode: a shell's, as a user has."""
    return {k: v for k, v in os.environ.items()
            if k not in numerics.PORTABLE_ENV and k != numerics.ENV_VAR}


def _run_python(code: str) -> list[str]:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", code], env=_bare_env(), capture_output=True,
                          text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout.split()


def test_importing_the_package_changes_no_environment_variable_and_loads_no_numerics():
    # The package and the command line's module (its main pins first: nothing at its top may
    # load NumPy) change nothing at all; no module of the package, imported one by one, sets
    # a variable of the numerics (the libraries they load set their own: torch, OpenCV).
    code = ("import importlib, os, pkgutil, sys; before = dict(os.environ)\n"
            "import bocurriculum, bocurriculum.cli, bocurriculum.numerics as n\n"
            "print([m for m in ('numpy', 'torch', 'numba') if m in sys.modules])\n"
            "print(sorted(set(os.environ.items()) ^ set(before.items())))\n"
            "mods = [m.name for m in pkgutil.walk_packages(bocurriculum.__path__, "
            "'bocurriculum.') if m.name != 'bocurriculum.__main__']\n"
            "for m in mods: importlib.import_module(m)\n"
            "keys = {*n.PORTABLE_ENV, n.ENV_VAR, n.ALLOW_VAR}\n"
            "print(len(mods), [k for k in sorted(keys) if os.environ.get(k) != before.get(k)])")
    loaded, changed, count, numerics_changed = _run_python(code)
    assert loaded == "[]", loaded
    assert changed == "[]", changed
    assert int(count) > 50 and numerics_changed == "[]", (count, numerics_changed)


def test_the_command_line_pins_before_numpy_loads():
    code = ("import os\n"
            "from bocurriculum.cli import main\n"
            "assert main(['presets', 'list']) == 0\n"
            "from bocurriculum import numerics\n"
            "numerics.configure_torch('portable')\n"
            "print(all(os.environ.get(k) == v for k, v in numerics.PORTABLE_ENV.items()), "
            "numerics.fingerprint()['numerics'])")
    assert _run_python(code)[-2:] == ["True", "portable"]


def test_local_workers_start_with_the_pins_of_a_driver_that_never_pinned():
    # The fork server imports NumPy (preloaded): only pins already in the environment it
    # started with make its workers' NumPy portable; the executor puts them there.
    code = ("from bocurriculum import numerics\n"
            "from bocurriculum.executors import LocalExecutor, local\n"
            "local.preload('numpy')\n"
            "with LocalExecutor(1) as ex:\n"
            "    ex.submit(0, numerics.fingerprint)\n"
            "    out = []\n"
            "    while not out:\n"
            "        out = ex.wait(120)\n"
            "(o,) = out\n"
            "print(o.value['numerics'] if o.ok else 'failed', o.value['machine']['late_imports']"
            " if o.ok else o.value)")
    assert _run_python(code)[-2:] == ["portable", "[]"]


def test_a_process_that_never_pinned_reports_its_libraries_late():
    code = ("import numpy, bocurriculum.numerics as n\n"
            "n.configure_torch('portable')\n"
            "fp = n.fingerprint()\n"
            "print(fp['numerics'], ','.join(fp['machine']['late_imports']))")
    assert _run_python(code)[-2:] == ["portable-late", "numpy,torch"]
