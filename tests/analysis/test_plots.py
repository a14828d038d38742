"""Figures (popsim.plots.figures): what each one draws, read back from the matplotlib
artists, on small synthetic tables (no simulation) and on one simulated beat per valve model."""

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_hex
from matplotlib.figure import Figure

from popsim.plots import figures as plots
from popsim.cohorts.grades import GRADES
from popsim.errors import InputError
from popsim.model.parameters import PARAMETERS

SWEEP_AREAS = [round(0.4 + 0.1 * i, 1) for i in range(17)]


def _grade(area: float) -> str:
    for name, band in GRADES.items():
        if band is not None and band[0] <= area < band[1]:
            return name
    return "none"


def _members(areas, rng, grades, categorical=False) -> pd.DataFrame:
    """Results rows with gradients that fall with area like a stenosis (MG ~ 1/A^2)."""
    n = len(areas)
    gradient = 12.0 / areas**2 * rng.lognormal(0, 0.2, n)
    frame = pd.DataFrame({
        "status": "ok", "area_cm2": areas, "grade": grades,
        "ao_mean_gradient_mmhg": gradient,
        "doppler_mean_gradient_mmhg": 1.1 * gradient,
        "ao_peak_velocity_m_s": np.sqrt(gradient / 2.4),
        "stroke_volume_ml": rng.normal(65, 8, n),
        "cardiac_output_l_min": rng.normal(4.5, 0.5, n),
        "valve_model": "M3",
        "sex": rng.choice(["female", "male"], n),
        "flow_gradient_class": np.where(areas < 1.0, np.where(
            gradient >= 40, "high-gradient", "normal-flow low-gradient"), ""),
    })
    if categorical:  # categories alphabetical: the plots must still order grades clinically
        for column in ("status", "grade", "valve_model", "sex"):
            values = sorted(set(frame[column]) | {"ok", "failed"}) if column == "status" \
                else sorted(set(frame[column]))
            frame[column] = pd.Categorical(frame[column], categories=values, ordered=True)
    return frame


@pytest.fixture
def graded_with_gap():
    """A graded cohort, an area per member, members only in [0.3, 0.6] and [1.0, 2.0]; two
    failed rows."""
    rng = np.random.default_rng(4)
    areas = np.r_[rng.uniform(0.3, 0.6, 150), rng.uniform(1.0, 2.0, 250)]
    frame = _members(areas, rng, [_grade(a) for a in areas], categorical=True)
    frame.loc[[3, 200], "status"] = "failed"
    frame.attrs["popsim"] = {"seed": 11}
    return frame


@pytest.fixture
def sweep():
    """A sweep: the same 20 members at each of 17 exact areas, plain string columns."""
    rng = np.random.default_rng(5)
    areas = np.repeat(SWEEP_AREAS, 20).astype(float)
    return _members(areas, rng, [f"area {a:g}" for a in areas])


def _lines(fig, gid):
    return [line for ax in fig.axes for line in ax.get_lines() if line.get_gid() == gid]


def _caption(fig) -> str:
    return next(t.get_text() for t in fig.texts if t.get_gid() == "caption")


# --- save ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".pdf", b"%PDF"),
                                           (".svg", b"<svg")])
def test_save_writes_each_format_and_makes_the_folder(sweep, tmp_path, suffix, magic):
    out = tmp_path / "new" / "folder" / f"figure{suffix}"
    assert plots.save(plots.distributions(sweep), out) == out
    head = out.read_bytes()[:2000]
    assert head.startswith(magic) if suffix != ".svg" else magic in head


def test_save_refuses_other_formats_naming_out(sweep, tmp_path):
    with pytest.raises(InputError) as refused:
        plots.save(plots.distributions(sweep), tmp_path / "figure.jpg")
    assert refused.value.field == "out" and ".pdf" in refused.value.allowed
    assert not (tmp_path / "figure.jpg").exists()


def test_figures_are_returned_not_written(graded_with_gap, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    figures = [plots.gradient_vs_area(graded_with_gap), plots.distributions(graded_with_gap)]
    assert all(isinstance(fig, Figure) for fig in figures)
    assert list(tmp_path.iterdir()) == []


# --- gradient against area -----------------------------------------------------------------------

def test_continuous_cohort_median_and_band_stay_where_members_are(graded_with_gap):
    fig = plots.gradient_vs_area(graded_with_gap)
    ok = graded_with_gap[graded_with_gap.status == "ok"]
    medians = _lines(fig, "median")
    assert len(medians) == 2
    for line in medians:
        x = np.asarray(line.get_xdata(), float)
        x = x[np.isfinite(x)]
        assert x.min() >= ok.area_cm2.min() and x.max() <= ok.area_cm2.max()
        assert not ((x > 0.65) & (x < 0.95)).any(), "median drawn where no member is"
        assert (x < 0.6).sum() >= 5 and (x > 1.0).sum() >= 5, "median on both sides of the gap"
    for ax in fig.axes:
        for band in (c for c in ax.collections if c.get_gid() == "band"):
            assert isinstance(band, PolyCollection)
            for path in band.get_paths():
                xs = path.vertices[:, 0]
                assert not ((xs > 0.65) & (xs < 0.95)).any(), "band spans the gap"


def test_continuous_median_follows_the_members(graded_with_gap):
    """The running median at an area is near the members' median around that area."""
    fig = plots.gradient_vs_area(graded_with_gap)
    line = next(line for line in _lines(fig, "median")
                if line.axes.get_ylabel().startswith("catheter mean gradient"))
    x, y = (np.asarray(v, float) for v in line.get_data())
    ok = graded_with_gap[graded_with_gap.status == "ok"]
    near = ok[(ok.area_cm2 - 1.5).abs() < 0.1].ao_mean_gradient_mmhg.median()
    at = np.nanargmin(np.abs(x - 1.5))
    assert y[at] == pytest.approx(near, rel=0.15)


def test_sweep_median_has_one_point_per_area(sweep):
    fig = plots.gradient_vs_area(sweep)
    line = next(line for line in _lines(fig, "median")
                if line.axes.get_ylabel().startswith("catheter mean gradient"))
    np.testing.assert_allclose(line.get_xdata(), SWEEP_AREAS)
    expected = sweep.groupby("area_cm2").ao_mean_gradient_mmhg.median()
    np.testing.assert_allclose(line.get_ydata(), expected.to_numpy())


def test_sweep_of_one_member_per_area_is_still_a_sweep(sweep):
    """Each area once: the 'area A' labels say sweep, so one point per area, not a running
    window."""
    one = sweep.groupby("area_cm2").head(1)
    line = _lines(plots.gradient_vs_area(one), "median")[0]
    np.testing.assert_allclose(line.get_xdata(), SWEEP_AREAS)


def test_doppler_median_only_with_its_column(sweep):
    assert len(_lines(plots.gradient_vs_area(sweep), "doppler median")) == 1
    without = sweep.drop(columns="doppler_mean_gradient_mmhg")
    assert _lines(plots.gradient_vs_area(without), "doppler median") == []


def test_gradient_area_labels_thresholds_and_colour_classes(graded_with_gap):
    fig = plots.gradient_vs_area(graded_with_gap, title="my title",
                                 color_by="flow_gradient_class")
    assert fig.get_suptitle() == "my title"
    assert all("[cm²]" in ax.get_xlabel() for ax in fig.axes)
    assert [ax.get_ylabel() for ax in fig.axes] == ["catheter mean gradient [mmHg]",
                                                    "Doppler peak jet velocity [m/s]"]
    levels = {round(line.get_ydata()[0], 6) for line in _lines(fig, "threshold")}
    assert levels == {20.0, 40.0, 3.0, 4.0}
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert {"high-gradient", "normal-flow low-gradient", "no class (not severe by area)"} <= \
        set(legend)


def _bands(fig, gid):
    return [c for ax in fig.axes for c in ax.collections if c.get_gid() == gid]


def test_both_panels_draw_the_interquartile_and_5_95_bands_with_legends(sweep,
                                                                        graded_with_gap):
    for frame in (sweep, graded_with_gap):
        fig = plots.gradient_vs_area(frame)
        assert len(_bands(fig, "iqr band")) == 2 and len(_bands(fig, "band")) == 2
        for ax in fig.axes:
            labels = [t.get_text() for t in ax.get_legend().get_texts()]
            assert {"5-95% of members", "interquartile range", "median"} <= set(labels)
            assert ax.get_xlabel() == "aortic valve area [cm²]"  # not the model's symbols


def test_a_continuous_colour_by_draws_a_colour_bar_not_a_legend_entry_per_value(
        graded_with_gap):
    frame = graded_with_gap.assign(heart_period=np.linspace(0.6, 1.2, len(graded_with_gap)))
    fig = plots.gradient_vs_area(frame, color_by="heart_period")
    bars = [ax for ax in fig.axes if ax.get_gid() == "colorbar"]
    assert len(bars) == 1 and bars[0].get_ylabel() == "heart period"
    panels = [ax for ax in fig.axes if ax.get_gid() != "colorbar"]
    assert all(len(ax.get_legend().get_texts()) <= 5 for ax in panels)
    width, height = fig.get_size_inches() * fig.dpi
    assert width <= 1500 and height <= 700  # the figure's size stays in bounds


def test_too_many_categories_to_colour_are_refused_by_name(graded_with_gap):
    frame = graded_with_gap.assign(label=[f"member {i}" for i in range(len(graded_with_gap))])
    with pytest.raises(InputError) as refused:
        plots.gradient_vs_area(frame, color_by="label")
    assert refused.value.field == "color_by" and "at most 12" in refused.value.allowed


def test_grades_are_coloured_in_order_from_light_to_dark(graded_with_gap):
    fig = plots.gradient_vs_area(graded_with_gap, color_by="grade")
    dots = {c.get_label(): c.get_facecolor()[0] for c in fig.axes[0].collections
            if c.get_gid() == "members"}
    order = [g for g in GRADES if g in dots]
    assert order == ["mild", "moderate", "critical"] or len(order) >= 3
    luminance = [0.299 * dots[g][0] + 0.587 * dots[g][1] + 0.114 * dots[g][2] for g in order]
    assert luminance == sorted(luminance, reverse=True), dict(zip(order, luminance))


def test_a_graded_cohort_is_framed_to_the_stenotic_range_and_says_what_is_left_out(
        graded_with_gap):
    healthy = graded_with_gap.assign(area_cm2=graded_with_gap.area_cm2.where(
        graded_with_gap.index % 10 != 0, 5.5))
    fig = plots.gradient_vs_area(healthy)
    assert all(ax.get_xlim() == (0.0, 2.5) for ax in fig.axes)
    assert "members outside 0-2.5 cm² not shown" in _caption(fig)
    wide = plots.gradient_vs_area(healthy, xlim=(0, 6))
    assert all(ax.get_xlim() == (0.0, 6.0) for ax in wide.axes)
    assert "not shown" not in _caption(wide)
    with pytest.raises(InputError) as refused:
        plots.gradient_vs_area(healthy, xlim=(2, 1))
    assert refused.value.field == "xlim"


def test_a_sweep_s_caption_counts_patients_and_areas(sweep):
    sweep = sweep.assign(patient_id=np.tile(np.arange(20), len(SWEEP_AREAS)))
    caption = _caption(plots.gradient_vs_area(sweep))
    assert caption.startswith(f"n=20 patients x {len(SWEEP_AREAS)} areas")


def test_no_member_ok_is_an_error_naming_the_results(sweep):
    with pytest.raises(InputError) as refused:
        plots.gradient_vs_area(sweep.assign(status="failed"))
    assert refused.value.field == "results"


# --- captions ------------------------------------------------------------------------------------

def test_population_caption_has_n_valve_model_and_seed(graded_with_gap):
    caption = plots.population_caption(graded_with_gap)
    assert "n=398" in caption and "of 400 rows" in caption
    assert "M3" in caption and "seed 11" in caption
    assert _caption(plots.gradient_vs_area(graded_with_gap)) == caption
    assert _caption(plots.distributions(graded_with_gap)) == caption


def test_population_caption_seed_from_attrs_or_none(sweep):
    assert "seed" not in plots.population_caption(sweep)
    sweep.attrs["seed"] = 7
    assert "seed 7" in plots.population_caption(sweep)
    mixed = sweep.assign(valve_model=np.where(sweep.index % 2, "M1", "M3"))
    assert "M1, M3" in plots.population_caption(mixed)


# --- distributions -------------------------------------------------------------------------------

def _tick_texts(ax):
    """Each tick's group (its first line; the lines below say its area band and n)."""
    return [t.get_text().split("\n")[0] for t in ax.get_xticklabels()]


def test_distributions_of_a_graded_cohort_by_grade_in_clinical_order(graded_with_gap):
    fig = plots.distributions(graded_with_gap)
    assert "by grade" in fig.get_suptitle()
    assert len(fig.axes) == 4
    for ax in fig.axes:  # categories are alphabetical; the order must be clinical
        assert _tick_texts(ax) == ["mild", "moderate", "critical"]
    labels = {ax.get_ylabel() for ax in fig.axes}
    assert labels == {"catheter mean gradient [mmHg]", "Doppler peak jet velocity [m/s]",
                      "stroke volume [mL]", "cardiac output [L/min]"}


def test_distributions_of_a_sweep_by_area_with_readable_ticks(sweep):
    fig = plots.distributions(sweep)
    assert "by aortic valve area [cm²]" in fig.get_suptitle()
    assert "n=20 each" in fig.get_suptitle()  # 17 boxes: n in the title, not under each
    fig.draw_without_rendering()  # lays the figure out as saving it does
    for ax in fig.axes:
        assert _tick_texts(ax) == [f"{a:g}" for a in SWEEP_AREAS]
        boxes = [t.get_window_extent() for t in ax.get_xticklabels()]
        for left, right in zip(boxes[:-1], boxes[1:]):
            assert left.x1 <= right.x0, "tick labels overlap"


def test_distributions_by_another_column_or_a_missing_one(sweep):
    fig = plots.distributions(sweep, by="sex")
    assert "by sex" in fig.get_suptitle()
    assert _tick_texts(fig.axes[0]) == ["female", "male"]
    with pytest.raises(InputError) as refused:
        plots.distributions(sweep, by="nothing")
    assert refused.value.field == "by"


# --- waveforms -----------------------------------------------------------------------------------

def _synthetic_beat() -> pd.DataFrame:
    """A beat with the aortic valve held closed until 0.10 s, opening over 20 ms (its area
    slow to start, as a cusp's is), open until 0.30 s, closed at 0.32 s; the mitral valve (no
    held state) opening from 0.45 s over 20 ms, closed at 0.90 s."""
    t = np.linspace(0, 1, 2001)
    ramp = np.clip((t - 0.10) / 0.02, 0, 1) ** 2 * np.clip((0.32 - t) / 0.02, 0, 1)
    held = np.where(t < 0.10, -1, np.where(t >= 0.32, -1, np.where(ramp >= 1, 1, 0)))
    mitral = np.clip((t - 0.45) / 0.02, 0, 1) * np.clip((0.90 - t) / 0.02, 0, 1)
    frame = pd.DataFrame({
        "time_s": t, "v_lv": 120 - 60 * ramp, "p_lv": 10 + 110 * np.sin(np.pi * t) ** 4,
        "p_as": 80 + 20 * ramp, "p_sat": 80 + 19 * ramp, "p_la": 10 + 0 * t,
        "q_ao": 400 * ramp, "q_mi": 300 * mitral, "ar_ao": 1e-5 + 0.2 * ramp,
        "ar_mi": 1e-5 + mitral, "ar_po": 1e-5 + ramp, "ar_ti": 1e-5 + mitral,
        "held_ao": held, "held_mi": 0,
    })
    return frame


def test_waveforms_mark_the_valve_events_in_every_time_panel():
    fig = plots.waveforms(_synthetic_beat(), "a beat")
    assert fig.get_suptitle() == "a beat"
    pv, pressure, flow, area = fig.axes[:4]
    for ax in (pressure, flow, area):
        gids = [line.get_gid() for line in ax.get_lines()]
        for event in ("ao-opens", "ao-closes", "mi-opens", "mi-closes"):
            assert gids.count(event) == 1, (ax.get_ylabel(), event)
    at = {line.get_gid(): line.get_xdata()[0] for line in flow.get_lines()}
    # The held state decides: the area ratio reaches 1% of its range 2 ms later.
    assert at["ao-opens"] == pytest.approx(0.10, abs=5e-4)   # leaves held closed
    assert at["ao-closes"] == pytest.approx(0.32, abs=5e-4)  # reaches held closed
    assert at["mi-opens"] == pytest.approx(0.45, abs=5e-4)   # area ratio leaves closed
    assert at["mi-closes"] == pytest.approx(0.90, abs=5e-4)
    labels = {line.get_label() for line in _lines(fig, "ao-opens")}
    assert labels == {"aortic valve opens"}
    pv_marks = [line.get_gid() for line in pv.get_lines() if line.get_gid() != "lv"]
    assert sorted(pv_marks) == ["ao-closes", "ao-opens", "mi-closes", "mi-opens"]


def test_waveforms_one_colour_per_quantity():
    fig = plots.waveforms(_synthetic_beat(), "a beat")
    colours = {}
    for line in (line for ax in fig.axes for line in ax.get_lines()):
        place = str(line.get_gid()).split("-")[0]  # 'ao-opens' is the aortic valve's
        colours.setdefault(place, set()).add(to_hex(line.get_color()))
    assert all(len(c) == 1 for c in colours.values()), colours
    assert {"lv", "la", "ao", "mi", "aortic_sinus", "systemic_arteries"} <= set(colours)
    assert len({c.pop() for c in colours.values()}) == len(colours), "a colour means two things"
    pv_loop = _lines(fig, "lv")
    assert {line.axes.get_ylabel() for line in pv_loop} == {"LV pressure [mmHg]",
                                                            "pressure [mmHg]"}


@pytest.fixture(scope="module")
def simulated_beats():
    from popsim.patient.simulate import simulate
    return {valve: simulate(valve=valve, case=3, waveform=True).waveform
            for valve in ("M1", "M3")}


@pytest.mark.parametrize("valve", ["M1", "M3"])
def test_simulated_beat_has_one_aortic_opening_before_its_closing(simulated_beats, valve):
    wave = simulated_beats[valve]
    fig = plots.waveforms(wave, valve)
    flow = fig.axes[2]
    opens = [line.get_xdata()[0] for line in flow.get_lines() if line.get_gid() == "ao-opens"]
    closes = [line.get_xdata()[0] for line in flow.get_lines() if line.get_gid() == "ao-closes"]
    assert len(opens) == 1 and len(closes) == 1 and opens[0] < closes[0]
    peak = wave.time_s[wave.q_ao.idxmax()]
    closed = wave[(wave.time_s < opens[0] - 0.01) | (wave.time_s > closes[0] + 0.01)]
    assert opens[0] < peak < closes[0] and closed.q_ao.abs().max() < 1.0
    assert abs(np.interp(opens[0], wave.time_s, wave.p_lv - wave.p_as)) < 15, "opens near the "\
        "crossing of LV and aortic pressures"


# --- Sobol indices -------------------------------------------------------------------------------

def _indices(**extra) -> pd.DataFrame:
    rows = [("ao_mean_gradient_mmhg", "lv_es", 0.1, 0.2), ("ao_mean_gradient_mmhg", "r_sar",
                                                          0.5, 0.6),
            ("ao_mean_gradient_mmhg", "c_sat", 0.0, 0.05),
            ("ao_peak_velocity_m_s", "lv_es", 0.6, 0.7), ("ao_peak_velocity_m_s", "r_sar",
                                                         0.0, 0.01),
            ("ao_peak_velocity_m_s", "c_sat", 0.2, 0.3)]
    frame = pd.DataFrame(rows, columns=["output", "parameter", "S1", "ST"])
    return frame.assign(S1_conf=0.02, ST_conf=0.03, **extra)


def _yticks(ax):
    return [t.get_text() for t in ax.get_yticklabels()]


def test_sobol_bars_readable_and_sorted_by_total_index():
    indices = _indices(base_samples=256, runs=256 * 10, area_cm2=0.8, seed=3,
                       valve_model="M3")
    fig = plots.sobol_bars(indices)
    gradient, velocity = fig.axes[:2]
    assert gradient.get_title() == "catheter mean gradient"  # an index has no unit
    assert velocity.get_title() == "Doppler peak jet velocity"

    def name(code):
        return f"{PARAMETERS[code].description} ({code})"
    assert _yticks(gradient) == [name("r_sar"), name("lv_es"), name("c_sat")]
    assert _yticks(velocity) == [name("lv_es"), name("c_sat"), name("r_sar")]
    top, bottom = gradient.get_ylim()[1], gradient.get_ylim()[0]
    assert top < bottom, "the largest ST (tick 0) is drawn on top"
    caption = _caption(fig)
    for text in ("N=256", "2560 runs", "0.8 cm²", "seed 3", "M3"):
        assert text in caption, text


def test_sobol_bars_take_the_tables_labels_and_old_tables():
    labelled = _indices(label=lambda f: "readable " + f.parameter)
    assert _yticks(plots.sobol_bars(labelled).axes[0])[0] == "readable r_sar"
    old = _indices().drop(columns=["S1_conf", "ST_conf"])
    old.loc[0, "parameter"] = "not_a_parameter"
    fig = plots.sobol_bars(old)
    assert "not_a_parameter" in _yticks(fig.axes[0])
    assert "N=" not in _caption(fig)


def test_distributions_colour_grades_in_order_and_say_n_and_the_bands(graded_with_gap):
    fig = plots.distributions(graded_with_gap)
    ax = fig.axes[0]
    ticks = [t.get_text() for t in ax.get_xticklabels()]
    ok = graded_with_gap[graded_with_gap.status == "ok"]
    counts = ok.grade.astype(str).value_counts()
    assert ticks[0] == f"mild\n1.5-2 cm²\nn={counts['mild']}"
    assert all("\nn=" in t for t in ticks) and "cm²" in ticks[-1]
    faces = [p.get_facecolor() for p in ax.patches if p.get_gid() == "box"]
    luminance = [0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2] for c in faces]
    assert luminance == sorted(luminance, reverse=True)  # mild lightest, critical darkest
    assert ax.get_ylabel() == "catheter mean gradient [mmHg]"
    levels = {round(line.get_ydata()[0], 6) for a in fig.axes[:2] for line in a.lines
              if line.get_gid() == "threshold"}
    assert levels == {20.0, 40.0, 3.0, 4.0}


def test_a_sweep_s_area_ticks_are_not_rotated(sweep):
    ax = plots.distributions(sweep).axes[0]
    assert {t.get_rotation() for t in ax.get_xticklabels()} == {0.0}
