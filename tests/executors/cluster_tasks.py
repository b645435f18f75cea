"""The search of a study on a multi-node Ray cluster whose nodes share no directory, for
``test_ray_cluster.py``.

:class:`NodeLocalTrial` is the study's :class:`~bocurriculum.study.trial.CurriculumTrial` run
from a working directory of the node it lands on (``NODE_ROOT/node_<id>``): the study's search
directory is relative, so a worker writes its run there and never into the driver's study; the
driver only gets what the run returns (``files``, shipped as bytes). Each attempt leaves a
marker in its node's directory and returns where it ran (node id, IP, host, pid, cwd) as
metrics, which the journal keeps. On the node named in ``NODE_ROOT/doomed`` a first attempt
trains, then holds its result until that node is removed.

Run as ``python cluster_tasks.py ADDRESS NODE_ROOT`` (cwd: the driver's directory) it runs
``Study(smoke, "study").search()`` with the Ray executor joined to ``ADDRESS``.
"""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from bocurriculum.study.trial import CurriculumTrial

HOLD_S = 300.0


def overrides(address: str = "") -> dict:
    """The smoke preset on the cluster: the search without the confirmation (it adds nothing
    here but two more runs)."""
    return {"search": {"executor": "ray", "parallel": 2, "ray_address": address,
                       "confirm_top": 0}}


def node_dir(node_root: str | Path, node_id: str) -> Path:
    return Path(node_root) / f"node_{node_id[:12]}"


def marker(kind: str, trial_id: int, seed: int, attempt: int) -> str:
    return f"{kind}_{trial_id}_{seed}_{attempt}.json"


@dataclass(frozen=True)
class NodeLocalTrial(CurriculumTrial):
    node_root: str = ""

    def __call__(self, point, trial_id, seed, attempt):
        import ray

        node = ray.get_runtime_context().get_node_id()
        here = node_dir(self.node_root, node)
        here.mkdir(parents=True, exist_ok=True)
        os.chdir(here)  # the search directory is relative: this node's own copy
        where = {"node_id": node, "node_ip": ray.util.get_node_ip_address(),
                 "hostname": socket.gethostname(), "pid": os.getpid(), "cwd": os.getcwd()}
        (here / marker("started", trial_id, seed, attempt)).write_text(json.dumps(where))
        out = super().__call__(point, trial_id, seed, attempt)
        doomed = Path(self.node_root) / "doomed"
        if attempt == 1 and doomed.exists() and doomed.read_text().strip() == node:
            (here / marker("holding", trial_id, seed, attempt)).write_text(json.dumps(where))
            time.sleep(HOLD_S)  # trained here; the node goes away before the result does
        out.update(where)
        return out


def main(address: str, node_root: str) -> None:
    import ray

    from bocurriculum.config import load_config
    from bocurriculum.study import pipeline, search_step

    # Workers cannot import this module: ship it by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    cfg = load_config("smoke", overrides=overrides(address))
    search_step.CurriculumTrial = partial(NodeLocalTrial, node_root=node_root)
    study = pipeline.Study(cfg, "study", progress=False)  # relative: the driver's cwd
    study.open()
    study.search()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
