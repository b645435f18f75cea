from bocurriculum.artefacts import SearchPick
from bocurriculum.report.signal import diagnostics_table, signal_sentences

DIAG = {"signal_sd": 0.01, "signal_sd_at_bound": True, "seed_sd": 40.0, "noise_sd": 90.0,
        "noise_source": "replicates", "n_observations": 22, "posterior_range": 0.004,
        "at_bound": ["constant_value=lower"], "warnings": ["close to the specified lower bound"],
        "log_likelihood": -120.0, "test": "F", "statistic": 0.8, "df": [10, 10],
        "p_value": 0.62, "flat": True, "effect_sd": 0.0, "effect_sd_upper": 54.3,
        "detectable_sd": 103.2, "power": 0.09, "power_effect_sd": 22.5}
WARM = [[62, 132, 294], [79, 158, 310], [95, 170, 325]]
OLD = {k: v for k, v in DIAG.items() if k not in ("test", "statistic", "df", "effect_sd",
                                                  "effect_sd_upper", "detectable_sd", "power",
                                                  "power_effect_sd", "signal_sd_at_bound")}


def best(point, **kw):
    return SearchPick(**{"trial": 3, "point": tuple(point), "phase": "confirm",
                         "objective": 517.2, "diagnostics": DIAG,
                         "warmup": tuple(tuple(p) for p in WARM),
                         "confirmed": ({"mean": 517.2}, {"mean": 440.0}, {"mean": 444.7}),
                         **kw})


def test_a_flat_search_gives_its_bound_and_power_not_no_effect():
    text = " ".join(signal_sentences(best([79, 158, 310]), {"manual": [79, 158, 310]}))
    assert "No curriculum effect larger than sd 54.3 over the searched points was detectable" in text
    assert "F(10, 10) = 0.8, p = 0.62" in text and "not evidence of no effect" in text
    assert "detects an effect of sd 103 with 80% power" in text and "power is 9%" in text
    assert "No curriculum effect detected" not in text and "no better than any" not in text
    assert "constant_value=lower" in text and "a limit, not an estimate" in text
    assert "warm-up point 2 of 3" in text
    assert "Manual curriculum's curriculum itself" in text
    assert "best of 3 confirmed candidates whose mean is 467.3" in text


def test_a_signal_is_reported_and_a_proposed_pick_is_not_called_a_warmup_point():
    diag = {**DIAG, "flat": False, "p_value": 0.001, "at_bound": [], "posterior_range": 80.0,
            "effect_sd": 61.0}
    text = " ".join(signal_sentences(best([70, 140, 300], diagnostics=diag),
                                     {"manual": [79, 158, 310]}))
    assert "The search found a signal" in text and "p = 0.001" in text
    assert "estimated sd of 61" in text
    assert "warm-up" not in text and "itself" not in text and "No curriculum" not in text


def test_untested_and_old_searches_are_named_and_the_tables_render():
    # a best.json from before the GP's diagnostics, read through its migration
    old = SearchPick.from_json({"trial": 1, "point": [1, 2, 3], "objective": 5.0}, 0)
    text = " ".join(signal_sentences(old, {}))
    assert "before the GP reported its diagnostics" in text
    text = " ".join(signal_sentences(best([1, 2, 3], diagnostics=OLD), {}))
    assert "predate the calibrated test" in text and "p = " not in text
    none = {**DIAG, "test": "none", "statistic": None, "p_value": None, "flat": None,
            "effect_sd": None, "effect_sd_upper": None, "detectable_sd": None, "power": None}
    assert "No test for a curriculum effect was possible" in signal_sentences(
        best([1, 2, 3], diagnostics=none), {})[0]
    table = diagnostics_table(DIAG)
    assert table.headers == ("GP diagnostic", "value")
    assert ("flat (p >= 0.05)", "yes") in table.rows
    rows = dict(table.rows)
    assert rows["signal sd of the GP (curriculum function)"].startswith("<= 0.01")
    assert rows["effect sd over the told points: estimate, 95% upper bound"] == "0, <= 54.3"
    assert ("flat (p >= 0.05)", "untested") in diagnostics_table(none).rows
    assert "test for a curriculum effect" not in dict(diagnostics_table(OLD).rows)
