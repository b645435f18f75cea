import signal
import subprocess
import sys
import time
from pathlib import Path

import executor_tasks as tasks
import pytest

from bocurriculum.executors import LocalExecutor, make_executor


def drain(executor, timeout=60):
    out, deadline = {}, time.time() + timeout
    while executor.pending and time.time() < deadline:
        out.update({o.key: o for o in executor.wait(5)})
    assert not executor.pending, "calls did not finish in time"
    return out


def test_results_errors_and_dead_workers_are_reported(tmp_path):
    with make_executor("local", 2) as ex:
        ex.submit("ok", tasks.square, 7)
        ex.submit("raises", tasks.fail, "nope")
        ex.submit("exit", tasks.exit_hard, 3)
        ex.submit("sigkill", tasks.kill_self_once, str(tmp_path / "marker"), 5)
        ex.submit("unpicklable", tasks.unpicklable_result)
        out = drain(ex)
    assert out["ok"].ok and out["ok"].value == 49
    assert not out["raises"].ok and "RuntimeError: nope" in out["raises"].value
    assert not out["exit"].ok and "exited with code 3" in out["exit"].value
    assert not out["sigkill"].ok and "killed by SIGKILL" in out["sigkill"].value
    assert not out["unpicklable"].ok and "could not be sent back" in out["unpicklable"].value


def test_a_killed_worker_fails_only_its_call_and_a_retry_succeeds(tmp_path):
    marker = str(tmp_path / "marker")
    with LocalExecutor(2) as ex:
        ex.submit("other", tasks.interval, 0.5)
        ex.submit("victim", tasks.kill_self_once, marker, 5)
        first = drain(ex)
        ex.submit("victim", tasks.kill_self_once, marker, 5)
        second = drain(ex)
    assert not first["victim"].ok and first["other"].ok  # no pool-wide breakage
    assert second["victim"].ok and second["victim"].value == 5


def test_runs_parallel_calls_at_once_and_queues_the_rest():
    with LocalExecutor(2) as ex:
        for key in "abc":
            ex.submit(key, tasks.interval, 0.5)
        assert ex.pending == 3
        out = drain(ex)
    (a0, a1, _), (b0, b1, _), (c0, _, _) = out["a"].value, out["b"].value, out["c"].value
    assert max(a0, b0) < min(a1, b1)  # a and b overlapped
    assert c0 >= min(a1, b1) - 0.05  # c waited for a free slot


def test_wait_times_out_and_keys_must_be_unique():
    with LocalExecutor(1) as ex:
        assert ex.wait(0.1) == []
        ex.submit(1, tasks.interval, 1.5)
        with pytest.raises(ValueError, match="key must be unique among calls in flight; 1"):
            ex.submit(1, tasks.square, 2)
        t = time.time()
        assert ex.wait(0.2) == [] and time.time() - t < 1.0
    assert ex.pending == 0  # shutdown dropped it


_PRELOAD_SCRIPT = """
import json, os, sys
import executor_tasks as tasks
from bocurriculum.config import load_config
from bocurriculum.executors import LocalExecutor
from bocurriculum.study.pipeline import preload_modules, start_workers

cfg = load_config("smoke")
mods = preload_modules(cfg)
start_workers(cfg)  # registers them and starts the fork server in the background
names = [*mods, "torch", "stable_baselines3", "bocurriculum.training"]
out = {}
with LocalExecutor(2) as ex:
    for key in range(3):
        ex.submit(key, tasks.preloaded, names)
    ex.submit("parent", tasks.parent_pid)
    while ex.pending:
        for o in ex.wait(60):
            out[str(o.key)] = o.value if o.ok else repr(o.error)
print(json.dumps({"mods": mods, "out": out, "pid": os.getpid()}))
"""


def test_workers_start_with_the_training_stack_imported_by_the_fork_server():
    # A process of its own: the fork server starts once per process, with the modules
    # registered by then, and this one's may have started in an earlier test.
    import json

    from bocurriculum.config import EnvConfig
    from bocurriculum.families.carracing import FAMILY

    assert "bocurriculum.envs.render" in FAMILY.preload(EnvConfig(obs_type="pixels"))
    proc = subprocess.run([sys.executable, "-c", _PRELOAD_SCRIPT], capture_output=True, check=False,
                          text=True, timeout=120, cwd=Path(tasks.__file__).parent)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "bocurriculum.envs.car_racing" in got["mods"]  # the family's env
    assert "bocurriculum.envs.render" not in got["mods"]  # its renderer only for pixels
    for key in range(3):
        assert all(got["out"][str(key)].values()), got["out"][str(key)]
    # forked by the fork server (a child of that process), not by its driver itself
    assert got["out"]["parent"] != got["pid"]


def test_worker_exits_when_its_driver_is_killed(tmp_path):
    pid_file = tmp_path / "pid"
    driver = subprocess.Popen([sys.executable, tasks.__file__, str(pid_file)])
    deadline = time.time() + 30
    while not pid_file.exists() or not pid_file.read_text():
        assert time.time() < deadline, "worker did not start"
        time.sleep(0.05)
    worker = int(pid_file.read_text())
    driver.send_signal(signal.SIGKILL)
    driver.wait(10)
    deadline = time.time() + 5
    while alive(worker) and time.time() < deadline:
        time.sleep(0.1)
    assert not alive(worker)


def alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


@pytest.mark.parametrize(("args", "match"), [
    (("dask", 2), r"executor must be one of \('local', 'ray'\); got 'dask'"),
    (("local", 0), "parallel must be an integer >= 1"),
    (("local", 2, "auto"), "ray_address is only used by the ray executor"),
])
def test_make_executor_validates(args, match):
    with pytest.raises(ValueError, match=match):
        make_executor(*args)


SCRIPT = """
import operator
from bocurriculum.executors.local import LocalExecutor

def run():
    with LocalExecutor(1) as ex:
        ex.submit("k", operator.add, 2, 3)
        print("result", ex.wait()[0].value)
{call}
"""


@pytest.mark.parametrize("call, ok", [
    ("run()", False),
    ('if __name__ == "__main__":\n    run()', True),
])
def test_a_script_without_a_main_guard_is_refused_in_one_line_naming_the_fix(tmp_path, call,
                                                                             ok):
    script = tmp_path / "study_script.py"
    script.write_text(SCRIPT.format(call=call))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=120, check=False)
    if ok:
        assert proc.returncode == 0 and "result 5" in proc.stdout, proc.stderr[-2000:]
    else:
        last = proc.stderr.strip().splitlines()[-1]
        assert proc.returncode == 1
        assert last.startswith("bocurriculum.errors.ScriptGuardError: ")
        assert f"{script} starts bocurriculum's worker processes at its top level" in last
        assert 'under `if __name__ == "__main__":`' in last
