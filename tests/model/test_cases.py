"""The paper's cases and the aortic opening (popsim.model.cases)."""

import pytest


def test_an_area_refusal_allows_only_areas_that_are_allowed():
    """The bounds are rounded inward: 4.792 was refused by a message allowing (.., 4.792]."""
    import re

    from popsim.errors import InputError
    from popsim.model.cases import bound_text, set_aortic_opening
    from popsim.model.parameters import default_vector

    assert bound_text(4.79163, up=False) == "4.791" and bound_text(4.79163, up=True) == "4.792"
    assert bound_text(0.000126412, up=True) == "0.0001265"
    with pytest.raises(InputError) as refused:
        set_aortic_opening(default_vector(), 9.0)
    low, high = map(float, re.match(r"in \((.*?), (.*?)\]", refused.value.allowed).groups())
    for area in (high, low * 1.001):
        set_aortic_opening(default_vector(), area)  # what the message allows is allowed
