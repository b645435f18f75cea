"""bocurriculum: robust deep RL through curricula found by Bayesian optimization.

Importing the package changes nothing in the process: no environment variable is set and no
environment is registered with Gymnasium. The numerics pins (:mod:`bocurriculum.numerics`)
are put in place where processes start: the command line, the executors' worker processes,
and the calls that run work in this process (``run_study``, ``train``); a script that wants
portable numbers calls ``bocurriculum.numerics.apply()`` before it imports NumPy or torch
(docs/numerics.md). ``import bocurriculum.envs`` registers
``bocurriculum/CarRacingObstacles-v0``.
"""

__version__ = "0.1.0"
