"""bocurriculum: robust deep RL through curricula found by Bayesian optimization."""

# First of all: pin the CPU code paths of NumPy, torch and Numba before they are imported
# (bocurriculum.numerics; BOCURRICULUM_NUMERICS=native leaves them to the machine).
from bocurriculum import numerics as _numerics

_numerics.apply()

from bocurriculum import envs  # noqa: F401  (registers the Gymnasium environments)

__version__ = "0.1.0"
