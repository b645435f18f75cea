from bocurriculum.report.signal import diagnostics_table, signal_sentences

DIAG = {"signal_sd": 0.01, "seed_sd": 40.0, "noise_sd": 90.0, "noise_source": "replicates",
        "n_observations": 22, "posterior_range": 0.004, "at_bound": ["constant_value=lower"],
        "warnings": ["close to the specified lower bound"], "log_likelihood": -120.0,
        "null_log_likelihood": -120.0, "lr_statistic": 0.0, "p_value": 1.0, "flat": True}
WARM = [[62, 132, 294], [79, 158, 310], [95, 170, 325]]


def best(point, **kw):
    return {"point": point, "phase": "confirm", "objective": 517.2, "diagnostics": DIAG,
            "warmup": WARM, "confirmed": [{"mean": 517.2}, {"mean": 440.0}, {"mean": 444.7}],
            **kw}


def test_a_flat_search_says_it_found_nothing_and_where_the_pick_came_from():
    text = " ".join(signal_sentences(best([79, 158, 310]), {"manual": [79, 158, 310]}))
    assert "No curriculum effect detected in this space at this budget" in text
    assert "p = 1" in text and "no better than any point of the space" in text
    assert "constant_value=lower" in text and "found no variation" in text
    assert "warm-up point 2 of 3" in text
    assert "Manual curriculum's curriculum itself" in text
    assert "best of 3 confirmed candidates whose mean is 467.3" in text


def test_a_signal_is_reported_and_a_proposed_pick_is_not_called_a_warmup_point():
    diag = {**DIAG, "flat": False, "p_value": 0.001, "at_bound": [], "posterior_range": 80.0}
    text = " ".join(signal_sentences(best([70, 140, 300], diagnostics=diag),
                                     {"manual": [79, 158, 310]}))
    assert "The search found a signal" in text and "p = 0.001" in text
    assert "warm-up" not in text and "itself" not in text and "No curriculum" not in text


def test_an_old_search_without_diagnostics_is_named_and_the_table_renders():
    text = " ".join(signal_sentences({"point": [1, 2, 3]}, {}))
    assert "before the GP reported its diagnostics" in text
    table = diagnostics_table(DIAG)
    assert table.headers == ("GP diagnostic", "value")
    assert ("flat (p >= 0.05)", "yes") in table.rows
