"""Training through the stage-sampler interface: every sampling name builds its sampler, and a
sampler registered from outside trains, checkpoints its state and resumes exactly."""

import csv
import pickle
from typing import ClassVar

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from bocurriculum.config import load_config
from bocurriculum.curriculum import Curriculum, CurriculumSchedule, StageSampler
from bocurriculum.curriculum import sampler as registry
from bocurriculum.families import get_setting
from bocurriculum.training import syllabus, train

CFG = load_config("smoke", overrides={"train": {"episodes": 16}})
STAGES = [dict(s.params) for s in get_setting("both").manual_curriculum(16).stages]


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_every_sampling_name_resolves_to_its_sampler():
    from bocurriculum.curriculum.schedule import BoxSampler, SequenceSampler, UniformSampler

    expected = {"sequence": SequenceSampler, "uniform": UniformSampler, "box": BoxSampler,
                "learning-progress": syllabus.LearningProgressSampler,
                "plr": syllabus.PLRSampler}
    assert set(expected) == set(registry.SAMPLINGS)
    for name, cls in expected.items():
        assert registry.sampler_class(name) is cls and cls.name == name


def test_plr_alone_brings_a_callback():
    pytest.importorskip("syllabus", reason="the [syllabus] extra is not installed")
    for name, callbacks in (("learning-progress", []), ("plr", ["PLRFeedback"])):
        owner = registry.build_sampler(CurriculumSchedule(Curriculum.drawn(STAGES, 16, name)),
                                       CFG)
        assert [type(cb).__name__ for cb in owner.callbacks()] == callbacks
        owner.stop()
    for name in ("sequence", "uniform", "box"):
        cur = (Curriculum.constant(STAGES[0], 16) if name == "sequence"
               else Curriculum.drawn(STAGES, 16, name))
        assert registry.build_sampler(CurriculumSchedule(cur), CFG).callbacks() == []


class Weakest(StageSampler):
    """Half the episodes on the stage of the lowest mean return so far, half uniform, drawn
    from a generator of its own: its state (the returns and the generator) decides every
    draw, so a resume that lost it would draw other stages."""

    name = "test-weakest"
    instances: ClassVar[list] = []

    def __init__(self, schedule, config=None, resumed=0):
        super().__init__(schedule, config, resumed)
        n = len(self.curriculum.stages)
        self.sums, self.counts = [0.0] * n, [0] * n
        self.rng = np.random.default_rng([77, schedule.seed])
        self.updates = []
        Weakest.instances.append(self)

    def draw(self):
        n = len(self.curriculum.stages)
        if self.rng.random() < 0.5:
            stage = int(self.rng.integers(n))
        else:
            stage = min(range(n), key=lambda i: self.sums[i] / max(self.counts[i], 1))
        return stage, dict(self.curriculum.stages[stage].params)

    def update(self, episode):
        self.sums[episode.stage] += episode.ret
        self.counts[episode.stage] += 1
        self.updates.append(episode)

    def state(self):
        return {"test-weakest": {"sums": list(self.sums), "counts": list(self.counts),
                                 "rng": self.rng.bit_generator.state}}

    def restore(self, state):
        saved = (state or {}).get("test-weakest")
        if saved is None:
            return False
        self.sums, self.counts = list(saved["sums"]), list(saved["counts"])
        self.rng.bit_generator.state = saved["rng"]
        return True


@pytest.fixture
def weakest():
    registry.register_sampler(Weakest)
    Weakest.instances = []
    yield Weakest
    registry.SAMPLERS.pop(Weakest.name)


class Interrupt(Exception):
    pass


class InterruptAfterCheckpoint(BaseCallback):
    """Stops the run (as a kill would) some episodes after its first checkpoint."""

    def __init__(self, run_dir):
        super().__init__()
        self.state = run_dir / "checkpoint" / "state.json"
        self.seen = 0

    def _on_step(self):
        if self.state.exists():
            self.seen += int(np.sum(self.locals["dones"]))
            if self.seen >= 3:
                raise Interrupt
        return True


def test_a_registered_sampler_trains_and_resumes_exactly(tmp_path, weakest):
    cur = Curriculum.drawn(STAGES, 16, weakest.name)
    schedule = CurriculumSchedule(cur)
    assert isinstance(registry.build_sampler(schedule), Weakest)
    ref = train(CFG, cur, tmp_path / "ref", progress=False)
    sampler = weakest.instances[-1]
    eps = read(tmp_path / "ref" / "episodes.csv")
    assert len(eps) == ref.episodes >= 16
    assert len({r["stage"] for r in eps}) > 1
    # update got every finished episode, in the log's order, with its stage, return, length
    assert [(e.stage, e.length) for e in sampler.updates] == [
        (int(r["stage"]), int(r["length"])) for r in eps]
    assert [e.ret for e in sampler.updates] == pytest.approx(
        [float(r["return"]) for r in eps], abs=1e-3)
    state = (tmp_path / "ref" / "checkpoint").glob("replay-*.pkl")
    assert "test-weakest" in pickle.loads(next(state).read_bytes())

    run = tmp_path / "run"
    with pytest.raises(Interrupt):
        train(CFG, cur, run, progress=False, callbacks=[InterruptAfterCheckpoint(run)])
    res = train(CFG, cur, run, progress=False)
    assert res.resumed == 1
    assert read(run / "episodes.csv") == eps
    assert res.evaluations == ref.evaluations
    from stable_baselines3 import PPO

    pa = PPO.load(run / "model_final.zip", device="cpu").policy.state_dict()
    pb = PPO.load(tmp_path / "ref" / "model_final.zip", device="cpu").policy.state_dict()
    assert all(np.array_equal(pa[k].numpy(), pb[k].numpy()) for k in pa)
