"""The golden run: a short training run whose episodes and weights are pinned here, so that
a CPU on which the portable numerics do not hold, or a dependency that changes the numbers,
fails loudly instead of drifting silently. Beside it the golden study: the smoke study's
``eval/summary.json`` and ``search/best.json``, byte for byte, so that a change to the
study's plumbing (how artefacts are written, how the search and the comparison read scores)
that moves any result is caught.

The run goes through the command line in a fresh process, as a user's does (the numerics
pins must precede NumPy's and torch's import). To refresh the digests on purpose, after a
change that is meant to change the numbers (say so in the commit and in docs/results.md)::

    .venv/bin/python tests/test_golden.py --refresh
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).with_name("golden.json")
COMMAND = ["train", "--scheme", "manual", "--preset", "smoke", "--seed", "3", "--quiet"]
STUDY_COMMAND = ["run", "--preset", "smoke", "--quiet"]
STUDY_FILES = ("eval/summary.json", "search/best.json")
REFRESH = ".venv/bin/python tests/test_golden.py --refresh"


def run_digests(run_dir: Path) -> dict[str, str]:
    """SHA-256 of the run's episode and validation logs and of its final weights (the policy's
    tensors in key order, values and shapes)."""
    import torch
    from stable_baselines3 import PPO

    out = {name: hashlib.sha256((run_dir / name).read_bytes()).hexdigest()
           for name in ("episodes.csv", "evaluations.csv")}
    params = PPO.load(run_dir / "model_final.zip", device="cpu").policy.state_dict()
    h = hashlib.sha256()
    for key in sorted(params):
        t = params[key].detach().cpu().contiguous()
        h.update(key.encode() + str(tuple(t.shape)).encode() + t.numpy().tobytes())
    out["weights"] = h.hexdigest()
    del torch
    return out


def golden_run(out: Path) -> dict[str, str]:
    subprocess.run([sys.executable, "-m", "bocurriculum", *COMMAND, "--out", str(out)],
                   check=True, capture_output=True, text=True)
    fp = json.loads((out / "fingerprint.json").read_text())
    assert fp["numerics"] == "portable", fp
    return run_digests(out)


def golden_study(out: Path) -> dict[str, str]:
    """SHA-256 of the smoke study's test summary and search pick."""
    subprocess.run([sys.executable, "-m", "bocurriculum", *STUDY_COMMAND, "--out", str(out)],
                   check=True, capture_output=True, text=True)
    return {name: hashlib.sha256((out / name).read_bytes()).hexdigest()
            for name in STUDY_FILES}


@pytest.mark.slow  # a whole smoke study, about a minute
def test_golden_study_matches_its_pinned_digests(tmp_path):
    expected = json.loads(GOLDEN.read_text())["study"]
    got = golden_study(tmp_path / "study")
    wrong = sorted(k for k in expected["digests"] if got.get(k) != expected["digests"][k])
    assert not wrong, (
        f"the smoke study's {wrong} changed (bocurriculum {' '.join(STUDY_COMMAND)}). A "
        "refactoring must leave them byte-identical; if the change of results is meant, "
        f"refresh the digests with `{REFRESH}` and say so in the commit.")


def test_golden_run_matches_its_pinned_digests(tmp_path):
    expected = json.loads(GOLDEN.read_text())
    got = golden_run(tmp_path / "run")
    fp = json.loads((tmp_path / "run" / "fingerprint.json").read_text())
    wrong = sorted(k for k in expected["digests"] if got.get(k) != expected["digests"][k])
    assert not wrong, (
        f"the golden run's {wrong} changed. Either this machine does not reproduce the "
        f"portable numerics (its fingerprint: {json.dumps(fp)}; the digests were made under "
        f"{json.dumps(expected['fingerprint'])}), or a change of code or dependency changed "
        f"the numbers. If the change is meant, refresh the digests with `{REFRESH}` and say "
        "so in the commit; if not, find what moved before going on.")


if __name__ == "__main__":  # pragma: no cover - the refresh command
    import tempfile

    if sys.argv[1:] != ["--refresh"]:
        sys.exit(f"usage: {REFRESH}")
    with tempfile.TemporaryDirectory() as tmp:
        digests = golden_run(Path(tmp) / "run")
        fp = json.loads((Path(tmp) / "run" / "fingerprint.json").read_text())
        study = golden_study(Path(tmp) / "study")
    fp.pop("machine", None)
    GOLDEN.write_text(json.dumps({"command": ["bocurriculum", *COMMAND],
                                  "digests": digests, "fingerprint": fp,
                                  "study": {"command": ["bocurriculum", *STUDY_COMMAND],
                                            "digests": study}}, indent=2) + "\n")
    print(f"wrote {GOLDEN}: {digests}, {study}")
