"""The study's confirmation picks its candidates with the configured spacing
(search.confirm_spacing reaches distinct_top), not with a default.

A whole search step of the smoke study (its warm-up and BO trials on two seeds each, then the
confirmation of two candidates, every one a real training run): `slow`, as the other tests
that run a study's steps are, so `make test` runs it and `make test-fast` leaves it out.
"""

import pytest

from bocurriculum.config import load_config
from bocurriculum.search import loop
from bocurriculum.study.pipeline import Study


@pytest.mark.slow  # a whole smoke search step (about 40 s on 2 cores)
@pytest.mark.parametrize("spacing", [2.5])  # not the default (1.0), which a constant would pass
def test_the_search_step_passes_its_spacing_to_the_candidate_choice(tmp_path, monkeypatch,
                                                                     spacing):
    seen = []
    real = loop.distinct_top

    def recording(ranked, k, spacing_, length_scales):
        seen.append((k, spacing_))
        return real(ranked, k, spacing_, length_scales)

    monkeypatch.setattr(loop, "distinct_top", recording)
    cfg = load_config("smoke", overrides={"search": {"confirm_spacing": spacing,
                                                     "confirm_top": 2},
                                          "study": {"schemes": ["default", "bo"]}})
    study = Study(cfg, tmp_path / "study", progress=False)
    study.open()
    study.search()
    assert seen == [(2, spacing)]
