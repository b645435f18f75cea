"""bocurriculum: robust deep RL through curricula found by Bayesian optimization."""

from bocurriculum import envs  # noqa: F401  (registers the Gymnasium environments)

__version__ = "0.1.0"
