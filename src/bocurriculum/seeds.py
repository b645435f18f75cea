"""The seed layout: every track seed a study uses, in one place.

=============================  ==================================  ===========================
what                           seeds                               where they are drawn
=============================  ==================================  ===========================
training seeds (by role)       0-99: search, first warm-up trial,  ``StudyConfig.seed_plan``
                               confirmation, final comparison
                               (disjoint)
training tracks of seed ``s``  ``s * TRACK_SEED_STRIDE + env``      ``training.run``
                               (a resume: a base drawn below
                               ``TRAINING_TRACKS_END - n_envs``)
test episodes                  ``[TEST_SEED_BASE,                  ``evaluation.sets``
                               TEST_SEED_BASE + SPLIT_SIZE)``
validation episodes            ``[VALIDATION_SEED_BASE, ... +       ``evaluation.sets``
                               SPLIT_SIZE)``; the periodic
                               validation from offset 0, the
                               search's final-evaluation objective
                               from ``FINAL_EVAL_OFFSET``
=============================  ==================================  ===========================

So training tracks (below 1,000,000 = ``TRAINING_TRACKS_END``: 100 seeds x 10,000 tracks)
never meet the test or validation tracks, test and validation never meet each other, and the
search's objective never scores the episodes its periodic validations saw. The config's
validation (``bocurriculum.config``) keeps every field inside these ranges. No heavy imports.
"""

TRACK_SEED_STRIDE = 10_000
"""Track seeds each training seed owns (its envs take ``seed * stride + env index``)."""
MAX_TRAINING_SEED = 100
"""Training seeds are in ``[0, MAX_TRAINING_SEED)``."""
TRAINING_TRACKS_END = TRACK_SEED_STRIDE * MAX_TRAINING_SEED
"""Every training track seed is below this (1,000,000), below the test split."""
SPLIT_SIZE = 1_000_000
"""Seeds per evaluation split."""
TEST_SEED_BASE = 1_000_000
"""First test seed: the test split is ``[1e6, 2e6)``."""
VALIDATION_SEED_BASE = 2_000_000
"""First validation seed: the validation split is ``[2e6, 3e6)``."""
FINAL_EVAL_OFFSET = 100_000
"""Offset in the validation split of the search's final-evaluation objective's episodes
(the periodic validation uses the offsets below it)."""

assert TRAINING_TRACKS_END <= TEST_SEED_BASE
assert TEST_SEED_BASE + SPLIT_SIZE <= VALIDATION_SEED_BASE
