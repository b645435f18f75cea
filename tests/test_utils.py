"""bocurriculum.utils: atomic writes that survive a kill and a power loss."""

import os

import pytest

from bocurriculum import utils
from bocurriculum.errors import OutputError


def test_an_atomic_write_flushes_the_file_then_its_directory(tmp_path, monkeypatch):
    synced = []
    real = os.fsync

    def fsync(fd):  # the real fsync, recording what it flushed
        synced.append(os.path.realpath(f"/proc/self/fd/{fd}"))
        real(fd)

    monkeypatch.setattr(utils.os, "fsync", fsync)
    target = tmp_path / "study.json"
    utils.write_json_atomic(target, {"a": 1})
    assert target.read_text() == '{\n  "a": 1\n}'
    assert synced == [str(tmp_path / "study.tmp.json"), str(tmp_path)]
    assert not (tmp_path / "study.tmp.json").exists()


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "x.json"
    utils.write_json_atomic(target, [1])
    with pytest.raises(RuntimeError), utils.atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert target.read_text() == "[\n  1\n]" and not (tmp_path / "x.tmp.json").exists()
    with pytest.raises(OutputError, match="cannot write .*missing"):
        utils.write_json_atomic(tmp_path / "missing" / "y.json", 1)
