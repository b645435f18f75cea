"""The study's search on a multi-node Ray cluster on this machine, with no shared directory.

``ray.cluster_utils.Cluster``: a head with 0 CPUs (it runs no task) bound to 127.0.0.1, and
worker nodes of 1 CPU each. Every task works in a directory of its own node
(:class:`cluster_tasks.NodeLocalTrial`); the driver, in another directory, gets each run's
results only as the bytes the run returns. One search (``Study.search()`` of the smoke preset without
its confirmation, ``parallel = 2``, executor ``ray`` joined by ``ray_address``) serves every
test:

1. it starts with one worker node, A: the first run trains on A, the second waits in Ray's
   queue;
2. node B is added and picks up the queued run;
3. node A is removed while its run holds a trained result: the run fails, the search retries
   it, and it trains again on B, where A's files are not.
"""

from __future__ import annotations

import importlib
import inspect
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import cluster_tasks
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.ray, pytest.mark.timeout(600)]  # full studies: make test runs them, make test-fast leaves them out

LOOPBACK = ("127.0.0.1", "::1", "0000:0000:0000:0000:0000:0000:0000:0001")


def _wait(what: str, ready, proc: subprocess.Popen, log: Path, timeout: float = 180.0):
    deadline = time.time() + timeout
    while True:
        got = ready()
        if got:
            return got
        if proc.poll() is not None:
            raise AssertionError(f"the driver ended (rc {proc.returncode}) while waiting for "
                                 f"{what}:\n{log.read_text()[-4000:]}")
        if time.time() > deadline:
            raise AssertionError(f"timed out waiting for {what}:\n{log.read_text()[-4000:]}")
        time.sleep(0.1)


def _markers(root: Path, kind: str) -> dict[str, list[str]]:
    """Marker files of ``kind`` by node directory name."""
    return {d.name: sorted(p.name for p in d.glob(f"{kind}_*.json"))
            for d in sorted(root.glob("node_*"))}


# ------------------------------------------------------------------------- sockets
def _listening(pids: set[int]) -> list[tuple[int, str, int]]:
    """``(pid, local address, port)`` of every listening TCP socket of ``pids``."""
    inodes: dict[str, int] = {}
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                try:
                    link = os.readlink(f"/proc/{pid}/fd/{fd}")
                except OSError:
                    continue
                if link.startswith("socket:["):
                    inodes[link[8:-1]] = pid
        except OSError:
            continue
    out = []
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[3] != "0A" or f[9] not in inodes:  # 0A: LISTEN
                continue
            hexip, hexport = f[1].split(":")
            if v6:
                words = [hexip[i:i + 8] for i in range(0, 32, 8)]
                raw = b"".join(bytes.fromhex(w)[::-1] for w in words)
                if raw[:12] == b"\0" * 10 + b"\xff\xff":  # v4-mapped
                    ip = ".".join(str(b) for b in raw[12:])
                else:
                    ip = ":".join(raw[i:i + 2].hex() for i in range(0, 16, 2))
            else:
                ip = ".".join(str(b) for b in bytes.fromhex(hexip)[::-1])
            out.append((inodes[f[9]], ip, int(hexport, 16)))
    return out


def _descendants(pid: int) -> set[int]:
    ppids = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            ppids[int(entry)] = int(stat.rsplit(")", 1)[1].split()[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in ppids.items() if pp in frontier} - found
        found |= frontier
    return found


def _kill_ray_worker(pid: int) -> None:
    try:
        if b"ray" in Path(f"/proc/{pid}/cmdline").read_bytes():
            os.kill(pid, 9)
    except OSError:
        pass  # gone already


def _forget_address() -> None:
    for name in ("ray._common.utils", "ray._private.utils"):  # where Ray versions keep it
        try:
            importlib.import_module(name).reset_ray_address()
            return
        except (ImportError, AttributeError):
            continue


# ------------------------------------------------------------------------- the search
@pytest.fixture(scope="module")
def cluster_search(tmp_path_factory):
    pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    root = tmp_path_factory.mktemp("ray_cluster")
    driver_dir, node_root = root / "driver", root / "nodes"
    driver_dir.mkdir()
    node_root.mkdir()
    log = root / "driver.log"
    fast_health = {"health_check_period_ms": 500, "health_check_failure_threshold": 3,
                   "health_check_initial_delay_ms": 0}
    no_auth = ({"enable_token_auth": False}  # else it writes a token to ~/.ray
               if "enable_token_auth" in inspect.signature(Cluster).parameters else {})
    cluster = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 0, "node_ip_address": "127.0.0.1", "include_dashboard": False,
        "_system_config": fast_health}, **no_auth)
    # The head recorded its address in /tmp/ray/ray_current_cluster, where any ray.init()
    # without an address on this machine (another test's local Ray, say) would join it: drop
    # it, everything here gets the address explicitly.
    _forget_address()
    seen: dict = {"sockets": [], "nodes": {}}
    proc = None
    try:
        node_a = cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        (node_root / "doomed").write_text(node_a.node_id)
        env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", SDL_VIDEODRIVER="dummy",
                   MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(
                       [str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]),
                   # ray.init(address="127.0.0.1:PORT") rewrites a loopback address to the
                   # IP this host would use towards 8.8.8.8, where a loopback-bound cluster
                   # does not listen; with this flag off Ray resolves "this node" to loopback.
                   RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0")
        with log.open("wb") as f:
            proc = subprocess.Popen([sys.executable, cluster_tasks.__file__, cluster.address,
                                     str(node_root)], cwd=driver_dir, stdout=f,
                                    stderr=subprocess.STDOUT, env=env)
        a_dir = cluster_tasks.node_dir(node_root, node_a.node_id)
        # 1. the first run starts on A; the other one has nowhere to run
        _wait("a run on node A", lambda: list(a_dir.glob("started_*")), proc, log)
        time.sleep(1.0)
        seen["queued_before_b"] = _markers(node_root, "started")
        # 2. a second node joins and takes the queued run
        node_b = cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        b_dir = cluster_tasks.node_dir(node_root, node_b.node_id)
        _wait("a run on node B", lambda: list(b_dir.glob("started_*")), proc, log)
        # 3. A goes away while its run holds a trained result
        _wait("A's run to finish training", lambda: list(a_dir.glob("holding_*")), proc, log)
        seen["sockets"] = _listening(_descendants(os.getpid()))
        cluster.remove_node(node_a, allow_graceful=False)
        rc = proc.wait(300)
        assert rc == 0, f"the search failed (rc {rc}):\n{log.read_text()[-4000:]}"
        seen["nodes"] = {"a": node_a.node_id, "b": node_b.node_id}
        seen["ips"] = {n.node_id: n.node_ip_address for n in
                       (cluster.head_node, node_a, node_b)}
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        cluster.shutdown()
        for path in node_root.glob("node_*/started_*.json"):  # a held worker that lingers
            _kill_ray_worker(json.loads(path.read_text())["pid"])
    return {"driver": driver_dir, "nodes_root": node_root, "log": log, **seen}


def _runs(driver: Path):
    from bocurriculum.search.journal import Journal

    with Journal(driver / "study" / "search" / "journal.sqlite") as journal:
        return {(r.trial, r.seed): r for r in journal.runs()}, journal.trials()


def test_the_search_completes_with_parallel_2_and_writes_its_pick(cluster_search):
    from bocurriculum.config import load_config

    driver = cluster_search["driver"]
    _, trials = _runs(driver)
    s = load_config("smoke", overrides=cluster_tasks.overrides()).search
    assert [t.status for t in trials] == ["done"] * (s.n_warmup + s.n_trials + s.confirm_top)
    best = json.loads((driver / "study" / "search" / "best.json").read_text())
    assert best["point"] in [list(t.point) for t in trials]
    assert (driver / "study" / "search" / "posterior.npz").exists()


def test_the_queued_run_waited_for_a_node_and_the_new_node_took_it(cluster_search):
    nodes = cluster_search["nodes"]
    a = cluster_tasks.node_dir(cluster_search["nodes_root"], nodes["a"]).name
    assert list(cluster_search["queued_before_b"]) == [a]  # only A existed: one run, on A
    assert len(cluster_search["queued_before_b"][a]) == 1
    runs, _ = _runs(cluster_search["driver"])
    first = {(1, 0), (1, 1)}  # the first trial's two seeds, submitted at once
    on_b = {key for key in first if runs[key].metrics["node_id"] == nodes["b"]}
    assert on_b == first  # the queued one as it joined, the retried one after A was gone
    assert {r.metrics["node_id"] for r in runs.values()} == {nodes["b"]}
    started_a = _markers(cluster_search["nodes_root"], "started")[a]
    assert len(started_a) == 1  # A ran one attempt (the one it lost)


def test_a_run_on_a_removed_node_is_retried_on_another(cluster_search):
    runs, _ = _runs(cluster_search["driver"])
    failed = [r for r in runs.values() if r.failures]
    assert len(failed) == 1, [(k, r.attempts, r.error) for k, r in runs.items()]
    run = failed[0]
    assert (run.status, run.attempts, run.failures) == ("done", 2, 1)
    assert re.search(r"NodeDiedError|WorkerCrashedError|node .*(died|dead)|worker .*died",
                     run.error or "", re.IGNORECASE), run.error
    if "NodeDiedError" in run.error:  # it names the node that went away
        assert cluster_search["nodes"]["a"] in run.error
    assert run.metrics["node_id"] == cluster_search["nodes"]["b"]
    others = [r for r in runs.values() if r is not run]
    assert all((r.status, r.attempts, r.failures) == ("done", 1, 0) for r in others)


def test_runs_trained_in_node_directories_and_came_back_as_bytes(cluster_search):
    driver, nodes_root = cluster_search["driver"], cluster_search["nodes_root"]
    runs, _ = _runs(driver)
    for (trial, seed), run in runs.items():
        node = cluster_tasks.node_dir(nodes_root, run.metrics["node_id"])
        assert Path(run.metrics["cwd"]) == node
        rel = Path("study") / "search" / run.artefacts["run_dir"]  # the study is relative
        mine, theirs = driver / rel, node / rel
        # the worker trained in its node's directory (checkpoints and all) ...
        assert (theirs / "checkpoint" / "state.json").exists(), theirs
        # ... and the driver holds only the files shipped back, byte for byte
        assert not (mine / "checkpoint").exists()
        for name in ("model_final.zip", "model_best.zip", "summary.json", "episodes.csv"):
            assert (mine / name).read_bytes() == (theirs / name).read_bytes(), (trial, seed, name)
    # the lost attempt's files stayed on the removed node
    a = cluster_tasks.node_dir(nodes_root, cluster_search["nodes"]["a"])
    assert list(a.glob("study/search/trials/*/seed_*/model_final.zip"))


def test_all_ray_traffic_stays_on_loopback(cluster_search):
    assert all(ip == "127.0.0.1" for ip in cluster_search["ips"].values())
    runs, _ = _runs(cluster_search["driver"])
    assert {r.metrics["node_ip"] for r in runs.values()} == {"127.0.0.1"}
    sockets = cluster_search["sockets"]
    assert sockets, "no listening socket found for the cluster's processes"
    wide = [s for s in sockets if s[1] not in LOOPBACK]
    assert not wide, f"sockets listening beyond loopback (pid, address, port): {wide}"
