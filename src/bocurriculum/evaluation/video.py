"""A GIF of a trained agent driving one evaluation episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bocurriculum.evaluation.sets import EpisodeSpec
from bocurriculum.utils import atomic_path


def quiet_sdl() -> None:
    """Before an env renders with pygame (SDL): no sound device (``SDL_AUDIODRIVER=dummy``
    unless set), and a private ``XDG_RUNTIME_DIR`` where it is unset or not a usable one
    (a directory of this user's, closed to others), so that SDL does not print "error:
    XDG_RUNTIME_DIR is invalid or not set in the environment." into the study's output, a
    line that looks like the package's own error. Frames render the same either way; a
    usable ``XDG_RUNTIME_DIR`` is left as it is."""
    import os
    import stat

    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")  # pygame-rendered envs need no sound
    current = os.environ.get("XDG_RUNTIME_DIR", "")
    try:
        st = os.stat(current) if os.path.isabs(current) else None
    except OSError:
        st = None
    usable = (st is not None and stat.S_ISDIR(st.st_mode) and st.st_mode & 0o077 == 0
              and (not hasattr(os, "getuid") or st.st_uid == os.getuid()))
    if not usable:
        import atexit
        import shutil
        import tempfile

        private = tempfile.mkdtemp(prefix="bocurriculum-xdg-")  # mode 0700
        atexit.register(shutil.rmtree, private, True)
        os.environ["XDG_RUNTIME_DIR"] = private


def record_video(policy, spec: EpisodeSpec, path: str | Path, env_kwargs: dict, family,
                 max_frames: int = 250) -> Path:
    """Drive ``policy`` (a policy factory, as :func:`~bocurriculum.evaluation.evaluate` takes:
    ``policy(envs, seeds)`` returns ``act(obs, active)``; e.g.
    :class:`~bocurriculum.training.ModelPolicy`) through the episode ``spec`` and write every
    other frame, ``max_frames`` at most, to the GIF ``path`` (atomically: a kill mid-write
    leaves no half GIF looking finished), in an env of ``family`` made with ``env_kwargs``
    and ``render_mode="rgb_array"``. CarRacing needs its fast renderer (an ImportError
    otherwise)."""
    import imageio.v3 as iio

    quiet_sdl()

    path = Path(path)
    env, obs = family.open(spec.params, env_kwargs, seed=spec.seed, render_mode="rgb_array")
    act = policy([env], [spec.seed])
    frames = []
    for t in range(max_frames * 2):
        obs, _, term, trunc, _ = env.step(act(obs[None], np.ones(1, bool))[0])
        if t % 2 == 0:
            frames.append(env.render())
        if term or trunc:
            break
    env.close()
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(frames), duration=40, loop=0)
    return path
