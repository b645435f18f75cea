"""The Ray executor on a real local Ray (num_cpus=2), started once for the module."""

import sys

import executor_tasks as tasks
import pytest

from bocurriculum.executors import make_executor

pytestmark = [pytest.mark.slow, pytest.mark.ray]  # full studies: make test runs them, make test-fast leaves them out


@pytest.fixture(scope="module")
def ray_executor():
    ray = pytest.importorskip("ray")
    # Workers cannot import the test modules: ship them by value instead.
    ray.cloudpickle.register_pickle_by_value(tasks)
    started_here = not ray.is_initialized()
    executor = make_executor("ray", 2)  # starts a local Ray with num_cpus=2
    yield executor
    executor.shutdown()
    ray.cloudpickle.unregister_pickle_by_value(tasks)
    if started_here:
        assert not ray.is_initialized()  # the executor stops the Ray it started


def test_two_trials_run_concurrently_and_errors_come_back(ray_executor):
    ray_executor.submit("a", tasks.interval, 1.5)
    ray_executor.submit("b", tasks.interval, 1.5)
    ray_executor.submit("err", tasks.fail, "nope")
    out = {}
    while ray_executor.pending:
        out.update({o.key: o for o in ray_executor.wait(60)})
    (a0, a1, pa), (b0, b1, pb) = out["a"].value, out["b"].value
    assert max(a0, b0) < min(a1, b1) and pa != pb  # overlapping, in two worker processes
    assert not out["err"].ok and "RuntimeError: nope" in out["err"].value


def test_search_survives_a_worker_killed_by_sigkill(ray_executor, tmp_path):
    from bocurriculum.search import CurriculumBO, Journal, run_search

    bounds = [[150, 250], [330, 450], [730, 830]]
    optimizer = CurriculumBO(bounds, [19.9, 26.5, 21.15], n_restarts=5)
    objective = tasks.KillFirstAttempt(str(tmp_path), trial=1)
    with Journal(tmp_path / "j.sqlite") as journal:
        result = run_search(objective, optimizer, journal, ray_executor,
                            [[160, 342, 740], [240, 438, 820]], 1, progress=False, poll_s=0.5)
    assert (tmp_path / "killed-1").exists()
    first = result.trials[0]
    assert (first.status, first.attempts, first.failures) == ("done", 2, 1)
    assert "WorkerCrashedError" in first.error  # the failed attempt's error is kept
    assert result.n_done == 3


def _snapshot(journal):
    return [(t.id, t.phase, t.point, t.seeds, t.status, t.objective, t.values)
            for t in journal.trials()]


def test_ray_and_local_searches_write_the_same_journal(ray_executor, tmp_path):
    """Same config, Ray with 2 workers and local with 1: the same trials and values."""
    from bocurriculum.search import CurriculumBO, Journal, run_search

    bounds = [[150, 250], [330, 450], [730, 830]]
    warm = [[160, 342, 740], [200, 390, 780], [240, 438, 820]]
    snaps = []
    for name, make in (("ray", lambda: ray_executor), ("local", lambda: make_executor("local", 1))):
        executor = make()
        try:
            with Journal(tmp_path / f"{name}.sqlite") as journal:
                run_search(tasks.noisy_value, CurriculumBO(bounds, [19.9, 26.5, 21.15],
                                                           n_restarts=5, n_candidates=200),
                           journal, executor, warm, 2, seeds=(0, 1), batch=2,
                           progress=False, poll_s=0.1)
                snaps.append(_snapshot(journal))
        finally:
            if name == "local":
                executor.shutdown()
    assert len(snaps[0]) == 5 and all(row[4] == "done" for row in snaps[0])
    assert snaps[0] == snaps[1]


def test_missing_ray_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    from bocurriculum.executors.ray import RayExecutor

    with pytest.raises(ImportError, match=r"pip install bocurriculum\[ray\]"):
        RayExecutor(1)


def test_workers_start_with_the_env_vars_and_every_node_is_probed(ray_executor):
    from bocurriculum import numerics

    with make_executor("ray", 1, env_vars={"BOCURRICULUM_TEST_MARK": "pinned"}) as ex:
        ex.submit("env", tasks.env_value, "BOCURRICULUM_TEST_MARK")
        (outcome,) = ex.wait(120)
        assert outcome.ok and outcome.value == "pinned"
    import ray

    prints = ray_executor.probe_all(numerics.probe, "portable")
    assert len(prints) == len([n for n in ray.nodes() if n["Alive"]]) >= 1
    assert all(p["numerics"] == "portable" and p["mkldnn"] is False for p in prints)
