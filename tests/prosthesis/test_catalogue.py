"""The prosthesis catalogue: every shipped family reads, every number has its source, and a
file that lacks what the model needs is refused naming the field."""

import math

import numpy as np
import pytest

from popsim.errors import InputError
from popsim.prosthesis.catalogue import (
    NOT_FOUND, load_catalogue, parse_catalogue, shipped_catalogues,
)
from popsim.prosthesis.model import condition_vector, open_to_prosthesis, read_area
from popsim.model.cases import base_area_cm2
from popsim.model.parameters import PARAMETER_INDEX

FAMILY = """
[prosthesis]
kind = "stented surgical"
sizing = "diameter"
sizing_source = "a test"

[[sizes]]
size = 21
annulus_low = 20.0
annulus_high = 22.0
annulus_source = "a test"
eoa_mean = 1.5
eoa_sd = 0.2
eoa_source = "a test"
internal_diameter_source = "not found"

[[sizes]]
size = 23
annulus_low = 22.0
annulus_high = 24.0
annulus_source = "a test"
eoa_mean = 1.8
eoa_sd = 0.3
eoa_source = "a test"
internal_diameter = 22.0
internal_diameter_source = "a test"
"""


def test_the_three_families_are_shipped_each_number_with_its_source():
    families = {load_catalogue(name).kind for name in shipped_catalogues()}
    assert families == {"balloon-expandable transcatheter", "self-expanding transcatheter",
                        "stented surgical"}
    for name in shipped_catalogues():
        family = load_catalogue(name)
        assert family.sizing_source.strip()
        for size in family.sizes:
            for source in (size.annulus_source, size.eoa_source,
                           size.internal_diameter_source):
                assert len(source) > 8
            # an internal diameter is a number or said to be missing
            assert math.isfinite(size.internal_diameter_mm) or \
                size.internal_diameter_source.startswith(NOT_FOUND)
        lows = [s.annulus_low for s in family.sizes]
        assert lows == sorted(lows)


def test_a_users_file_reads_like_a_shipped_one(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(FAMILY)
    family = load_catalogue(path)
    assert family.name == "mine" and [s.label for s in family.sizes] == [21, 23]
    assert math.isnan(family.sizes[0].internal_diameter_mm)
    assert family.sizes[1].internal_diameter_mm == 22.0


@pytest.mark.parametrize("old, new, field", [
    ('eoa_mean = 1.5\n', '', "sizes[0].eoa_mean"),
    ('eoa_sd = 0.2', 'eoa_sd = 1.6', "sizes[0].eoa_sd"),
    ('sizing = "diameter"', 'sizing = "volume"', "prosthesis.sizing"),
    ('kind = "stented surgical"', 'kind = "mechanical"', "prosthesis.kind"),
    ('annulus_high = 22.0', 'annulus_high = 19.0', "sizes[0].annulus_high"),
    ('eoa_source = "a test"\ninternal_diameter_source = "not found"',
     'eoa_source = "a test"\ninternal_diameter_source = "a paper"', "sizes[0].internal_diameter"),
    ('annulus_source = "a test"\neoa_mean = 1.5', 'annulus_source = ""\neoa_mean = 1.5',
     "sizes[0].annulus_source"),
    ('size = 21', 'size = 21\ncolour = "red"', "sizes[0].colour"),
    ('sizing = "diameter"', 'sizing = "diameter"\noverlapp = "smaller"', "prosthesis.overlapp"),
    ('kind = "stented surgical"', 'kind = "stented surgical"\nname = 7', "prosthesis.name"),
    ('[prosthesis]', '[extras]\nx = 1\n\n[prosthesis]', "extras"),
])
def test_a_catalogue_without_what_the_model_needs_is_refused_naming_the_field(old, new, field):
    assert old in FAMILY
    with pytest.raises(InputError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_catalogue(FAMILY.replace(old, new, 1), "bad")


def test_an_unknown_family_names_the_shipped_ones():
    with pytest.raises(InputError, match="sapien3"):
        load_catalogue("sapien4")


def test_the_prosthesis_opens_the_valve_to_its_effective_area():
    vector = condition_vector(load_catalogue("sapien3").sizes[1], "area", 1.0)
    params = np.tile(vector[:, None], (1, 3))
    open_to_prosthesis(params, np.array([1.2, 1.7, 2.1]))
    area = params[PARAMETER_INDEX["ar_max_ao"]] * base_area_cm2(
        params[PARAMETER_INDEX["d_base_ao"]])
    np.testing.assert_allclose(area, [1.2, 1.7, 2.1], rtol=1e-12)


@pytest.mark.parametrize("name", sorted(shipped_catalogues()))
def test_every_size_reads_its_catalogue_area_under_the_test_conditions(name):
    # The model's effective area as echo reads it (continuity: outflow stroke volume over the
    # jet's velocity-time integral, traced as the Doppler reading traces it), on the paper's
    # patient with the size's mid-range annulus: within 5% of the catalogue's.
    family = load_catalogue(name)
    for size in family.sizes:
        vector = condition_vector(size, family.sizing, size.eoa_mean_cm2)
        read = read_area(vector, "M3")
        assert read == pytest.approx(size.eoa_mean_cm2, rel=0.05), size.name


def test_the_reading_is_the_continuity_equation_not_the_opening():
    # An M3 valve read over all of its forward flow (the opening surge included) gives less
    # than its opening; the traced reading gives the opening (docs/valve_replacement.md)
    from popsim.patient.simulate import simulate
    size = load_catalogue("sapien3").sizes[1]
    result = simulate(valve="M3", parameters=condition_vector(size, "area", 1.7),
                      steady=True, waveform=True)
    wave = result.waveform
    forward = wave["q_ao"].to_numpy() > 0
    t = wave["time_s"].to_numpy()
    q = np.where(forward, wave["q_ao"].to_numpy(), 0.0)
    v = np.where(forward, wave["velocity_ao"].to_numpy(), 0.0)
    raw = np.trapezoid(q, t) / (100 * np.trapezoid(v, t))
    assert raw < 0.995 * 1.7
    assert read_area(condition_vector(size, "area", 1.7), "M3") == pytest.approx(1.7, rel=1e-3)


@pytest.mark.parametrize("key", ["kind", "sizing", "overlap"])
def test_a_choice_given_as_a_table_is_refused_naming_it(key):
    """`sizing = {"female" = 0}` raised a TypeError (a dict is not hashable) from the
    membership test (found by the long fuzz of mutated catalogues)."""
    text = shipped_catalogues()["evolut_pro"].read_text()
    line = next(line for line in text.splitlines() if line.startswith(f"{key} = ")) \
        if key != "overlap" else 'overlap = "larger"'
    mutated = text.replace(line, f'{key} = {{"female" = 0, "male" = 0}}')
    with pytest.raises(InputError, match=rf"prosthesis\.{key} must be one of"):
        parse_catalogue(mutated, "fuzz")
