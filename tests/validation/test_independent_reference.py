"""popsim at its default tolerances against an independent implementation of the same model
(tests/data/independent_reference.json): every summary within 3%, all models and cases."""

import pytest

from popsim import simulate

CASES = [(m, c) for m in ("M1", "M2", "M3") for c in range(1, 6)]


@pytest.mark.parametrize("model, case", CASES)
def test_summaries_agree_within_three_percent(independent_reference, model, case):
    reference = independent_reference[model][str(case)]
    result = simulate(model, case)
    assert result.status == "ok"
    for name, expected in reference.items():
        assert result.summary[name] == pytest.approx(expected, rel=0.03), name
