"""Portable numerics: the same numbers on every x86-64 CPU with AVX2, and a fingerprint of
what a run's numbers depend on.

Several libraries under a training run pick their floating-point code path by the CPU they
find, so two machines running the same seeded run can part ways after a few updates:

====================  =====================================  ==============================
library               chooses by                             pinned (``portable``) to
====================  =====================================  ==============================
torch (ATen kernels)  the widest ISA it was built for        ``ATEN_CPU_CAPABILITY=avx2``
MKL (torch's GEMM)    CPU vendor and model                   ``MKL_CBWR=COMPATIBLE,STRICT``
oneDNN (torch conv)   ISA and cache sizes (blocking)         off: ATen's own convolution
OpenBLAS (NumPy dot)  CPU model                              ``OPENBLAS_CORETYPE=Haswell``
NumPy's SIMD loops    the widest ISA (AVX-512 SVML sin/cos)  AVX-512 targets disabled
Numba (env kernels)   the host CPU, Intel SVML if present    ``NUMBA_CPU_NAME=haswell``, no SVML
threads               the machine's cores                    one intra-op thread
====================  =====================================  ==============================

The variables must be in the environment before NumPy, torch and Numba are imported, so
:func:`apply` is called where processes start, never at import (``import bocurriculum``
changes no environment variable):

- the command line (``bocurriculum``, ``python -m bocurriculum``): first of all in
  :func:`bocurriculum.cli.main`, before anything imports NumPy;
- worker processes: the local executor puts the pins into the driver's environment before it
  starts its fork server or a spawned worker (they inherit it), Ray tasks get
  :func:`environment` through their ``runtime_env``, and each worker calls :func:`apply` as it
  starts a call;
- the calls that run work in the caller's process (``run_study``, ``train``), where NumPy and
  torch may already be loaded: their pins then come late, and :func:`fingerprint` says so
  (``portable-late``) unless the process started with them in its environment.

A script that wants portable numbers in its own process calls :func:`apply` before it
imports NumPy, torch or any module of the package that does (docs/numerics.md). The mode comes
from ``BOCURRICULUM_NUMERICS`` (``portable``, the default, or ``native``); a study's
``train.numerics`` sets it for its workers, and the command line restarts itself when the
config asks for the other mode.

``native`` leaves every library to choose (faster on some machines, see docs/benchmarks.md)
and makes the CPU's model part of the fingerprint, since MKL's path depends on it.

Other platforms (ARM, CPUs without AVX2) and GPUs cannot run these code paths: results there
are comparable but not bit-identical, and :func:`warnings_for` says so.
"""

from __future__ import annotations

import os
import platform
import sys

MODES = ("portable", "native")
ENV_VAR = "BOCURRICULUM_NUMERICS"

#: The environment of portable mode (see the module docstring for why each one).
PORTABLE_ENV = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "COMPATIBLE,STRICT",
    "MKL_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_CORETYPE": "Haswell",
    "OPENBLAS_NUM_THREADS": "1",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "NUMBA_CPU_NAME": "haswell",
    "NUMBA_DISABLE_INTEL_SVML": "1",
}

#: Distributions whose versions a run's numbers depend on (``fingerprint()["versions"]``).
VERSIONED = ("torch", "numpy", "gymnasium", "box2d", "stable-baselines3", "scikit-learn",
             "numba", "opencv-python-headless", "scipy")

_NUMERIC_MODULES = ("numpy", "torch", "numba")
#: This process's mode once :func:`apply` ran (None before), and the numerical libraries it
#: had loaded by then without the pins in its environment.
_state: dict = {"mode": None, "late": ()}


def current_mode() -> str:
    """The mode this process runs in: ``BOCURRICULUM_NUMERICS``, else ``portable``."""
    mode = os.environ.get(ENV_VAR, "portable")
    if mode not in MODES:
        from bocurriculum.errors import ConfigError

        raise ConfigError(f"{ENV_VAR} must be one of {list(MODES)}; got {mode!r}")
    return mode


def environment(mode: str) -> dict[str, str]:
    """The variables a worker process of ``mode`` starts with (empty for ``native``)."""
    return dict(PORTABLE_ENV) if mode == "portable" else {}


def apply(mode: str | None = None) -> str:
    """Put ``mode``'s variables into ``os.environ`` (``portable``: forced over any already
    there; ``native``: the pinned ones removed where they hold portable's values) and
    remember which numerical libraries this process had imported before (their code paths
    are then already chosen: :func:`fingerprint` reports it). Returns the mode."""
    mode = current_mode() if mode is None else mode
    if mode not in MODES:
        from bocurriculum.errors import ConfigError

        raise ConfigError(f"train.numerics must be one of {list(MODES)}; got {mode!r}")
    # Libraries imported under an environment that already held the pins (a worker started
    # with them: the fork server's children, Ray tasks with their runtime_env) are pinned.
    inherited = _pins_in_environment(mode)
    os.environ[ENV_VAR] = mode
    if mode == "portable":
        os.environ.update(PORTABLE_ENV)
    else:
        for key, value in PORTABLE_ENV.items():
            if os.environ.get(key) == value:
                del os.environ[key]
    if _state["mode"] != mode:
        _state["mode"] = mode
        _state["late"] = () if inherited else tuple(m for m in _NUMERIC_MODULES
                                                    if m in sys.modules)
    return mode


def _pins_in_environment(mode: str) -> bool:
    """Whether this process's environment holds ``mode``'s pins (portable mode only)."""
    return mode == "portable" and all(os.environ.get(k) == v for k, v in PORTABLE_ENV.items())


def _late(mode: str) -> tuple[str, ...]:
    """The numerical libraries loaded without the pins: as :func:`apply` found them, or, in a
    process that never called it, every one loaded unless its environment holds the pins
    (a process started with them: they took effect at each library's import)."""
    if _state["mode"] is not None:
        return _state["late"]
    if _pins_in_environment(mode):
        return ()
    return tuple(m for m in _NUMERIC_MODULES if m in sys.modules)


def configure_torch(mode: str, threads: int = 1) -> None:
    """The in-process part of ``mode`` for torch (call after ``import torch``, before any
    work): intra-op threads, and oneDNN off in portable mode (ATen's own convolution, whose
    GEMM is MKL's pinned one)."""
    import torch

    torch.set_num_threads(1 if mode == "portable" else threads)
    if mode == "portable":
        torch.backends.mkldnn.enabled = False


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def fingerprint(device: str = "cpu") -> dict:
    """What this process's numbers depend on. Two runs with equal fingerprints compute the
    same numbers from the same config; :func:`differences` compares two.

    ``mode`` is ``portable`` only where the pins took effect: NumPy, torch and Numba imported
    after :func:`apply` or under pins the process started with (else ``portable-late``; a
    process that never pinned is late too), torch's capability AVX2 and no GPU. The
    CPU model is part of it in ``native`` mode only (MKL's path follows it); ``machine``
    records it always and is not compared."""
    import torch

    mode = _state["mode"] or current_mode()
    late = _late(mode)
    capability = torch.backends.cpu.get_cpu_capability()
    effective = mode
    if mode == "portable" and (late or capability != "AVX2" or not device.startswith("cpu")):
        effective = "portable-late" if late else "portable-unavailable"
    out = {
        "numerics": effective,
        "arch": platform.machine(),
        "cpu_capability": capability,
        "mkl_cbwr": os.environ.get("MKL_CBWR", "") if mode == "portable" else "native",
        "mkldnn": bool(torch.backends.mkldnn.enabled),
        "torch_threads": int(torch.get_num_threads()),
        "device": device,
        "versions": {d: _version(d) for d in VERSIONED},
    }
    if mode == "native":
        out["cpu"] = _cpu_model()
    out["machine"] = {"cpu": _cpu_model(), "python": platform.python_version(),
                      "system": platform.system(), "late_imports": list(late)}
    return out


def differences(a: dict, b: dict) -> list[str]:
    """The compared fields where two fingerprints differ, as ``key: a != b`` (``machine`` is
    not compared; an empty fingerprint, from before fingerprints, matches anything)."""
    if not a or not b:
        return []
    out = []
    for key in sorted((set(a) | set(b)) - {"machine"}):
        va, vb = a.get(key), b.get(key)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += [f"{key}.{k}: {va.get(k)} != {vb.get(k)}" for k in sorted(set(va) | set(vb))
                    if va.get(k) != vb.get(k)]
        elif va != vb:
            out.append(f"{key}: {va} != {vb}")
    return out


def warnings_for(fp: dict) -> list[str]:
    """One-line warnings for a fingerprint whose numbers other machines will not repeat."""
    out = []
    if fp.get("numerics") == "portable-late":
        late = ", ".join(fp.get("machine", {}).get("late_imports", []))
        out.append(f"numerics: {late} imported before the numerics were pinned, so their CPU "
                   "code paths are not pinned; call bocurriculum.numerics.apply() before "
                   "importing them (or use the command line) for numbers that repeat on other "
                   "machines")
    elif fp.get("numerics") == "portable-unavailable":
        out.append(f"numerics: portable mode pins x86-64 AVX2 CPU code paths, which this "
                   f"{fp.get('arch')} {fp.get('device')} run (capability "
                   f"{fp.get('cpu_capability')}) cannot use: results are comparable with, "
                   "but not bit-identical to, those of x86-64 AVX2 CPUs")
    return out


ALLOW_VAR = "BOCURRICULUM_ALLOW_MIXED_FINGERPRINTS"


def mixing_allowed() -> bool:
    """Whether results of different fingerprints may meet in one study or run
    (``--allow-mixed-fingerprints`` sets ``BOCURRICULUM_ALLOW_MIXED_FINGERPRINTS=1``)."""
    return os.environ.get(ALLOW_VAR, "") not in ("", "0")


def mixed_error(what: str, diffs: list[str]):
    """The one-line error of results computed under other fingerprints."""
    from bocurriculum.errors import ResumeError

    shown = "; ".join(diffs[:4]) + ("; ..." if len(diffs) > 4 else "")
    return ResumeError(
        f"{what} was computed under another numerics fingerprint ({shown}), so its numbers "
        "would mix with this machine's: rerun where it started, use a new --out directory, "
        "or pass --allow-mixed-fingerprints to go on anyway")


def check_same(path, fp: dict, what: str) -> None:
    """Store ``fp`` at ``path`` (JSON) the first time; later, raise :func:`mixed_error` if the
    stored one differs (unless :func:`mixing_allowed`)."""
    import json
    from pathlib import Path

    path = Path(path)
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except (OSError, ValueError):
            stored = {}
        diffs = differences(stored, fp)
        if diffs and not mixing_allowed():
            raise mixed_error(what, diffs)
        return
    from bocurriculum.utils import write_json_atomic

    write_json_atomic(path, fp)


def probe(mode: str, threads: int = 1, device: str = "cpu") -> dict:
    """A worker's fingerprint, configured as its training runs are (executors'
    ``probe_all``; module level, so that it pickles)."""
    apply(mode)
    configure_torch(mode, threads)
    return fingerprint(device)
