"""What a cohort definition predicts, beside published patient series (docs/population.md).

    popsim cohort --n 400 --grade all --seed 11 --out default-all.parquet
    popsim cohort --n 400 --grade all --seed 11 --spec cohorts/nominal_adult_aortic_stenosis.toml \
        --out nominal-all.parquet
    python research/population_report.py default-all.parquet nominal-all.parquet \
        --figure docs/figures/population.png

prints, per file, the baseline by grade, the shares of valves below 1.0 cm2 with a Doppler mean
gradient < 40 mmHg (all, and at LVEF >= 50%), the flow-gradient classes, the jet velocity and
ejection time by grade, the gradient at an area of 1.0 cm2 and the area where the median
gradient reaches 40 mmHg, the gradient and jet velocity at 0.6, 0.8 and 1.0 cm2, the four
flow-gradient classes at LVEF >= 50 % by area band; and draws the figure. With --targets, each
targets file's observables over the members its selection keeps. The published numbers it
draws are those of docs/population.md, each with its source there.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import popsim  # noqa: E402

GRADES = ["none", "mild", "moderate", "severe", "critical"]
# Published series (docs/population.md, "Beside patients")
LOW_GRADIENT_SHARES = {  # share of area < 1.0 cm2 with mean gradient < 40 mmHg, LVEF >= 50 %
    "Eleid 2013 (n = 1,704)": 0.238, "Minners 2010, catheter (n = 238)": 0.357,
    "Michelena 2013, average LVOT": 0.37, "Galian-Gay 2022 (n = 1,391)": 0.459,
}
GRADIENT_AT_AREA = [  # (area cm2, mean gradient mmHg, label)
    (1.0, 21.0, "Minners 2008: 1.0 cm2 at 21 mmHg"),
    (0.75, 40.0, "Minners 2008: 40 mmHg at 0.75 cm2"),
    (1.0, 35.0, "Michelena 2013: 1.0 cm2 at 35 mmHg (average LVOT)"),
]
VELOCITY_BY_GRADE = {"moderate": (3.1, 0.5, "SEAS mild-moderate"),
                     "critical": (5.0, 0.8, "severe, AVA 0.6 +- 0.2 (n = 408)")}
EJECTION_TIME_NONE = (292.0, 23.0, "healthy adults (n = 1,969)")


def ok_members(path: str):
    frame = popsim.read(path)
    return frame[frame.status.astype(str) == "ok"].copy()


def baseline(frame) -> list[str]:
    lines = [f"{'grade':<9} {'n':>5} {'LVEF %':>11} {'systolic':>11} {'diastolic':>11} "
             f"{'HR':>9} {'SVi':>11} {'Vmax m/s':>15} {'ET ms':>11} {'MG mmHg':>12}"]
    for grade in GRADES:
        g = frame[frame.grade.astype(str) == grade]
        if g.empty:
            continue

        def ms(x):
            return f"{np.mean(x):5.1f} ± {np.std(x):4.1f}"
        v = g.ao_peak_velocity_m_s
        lines.append(
            f"{grade:<9} {len(g):>5} {ms(100 * g.lv_ejection_fraction):>11} "
            f"{ms(g.systemic_arterial_systolic_mmhg):>11} "
            f"{ms(g.systemic_arterial_diastolic_mmhg):>11} {np.mean(60 / g.heart_period):9.1f} "
            f"{ms(g.stroke_volume_index_ml_m2):>11} "
            f"{v.median():4.2f} [{v.quantile(.25):.2f}-{v.quantile(.75):.2f}] "
            f"{ms(1000 * g.ejection_time_s):>11} {ms(g.doppler_mean_gradient_mmhg):>12}")
    return lines


def severe_shares(frame) -> dict[str, float]:
    small = frame[frame.area_cm2 < 1.0]
    preserved = small[small.lv_ejection_fraction >= 0.5]
    shares = {"members below 1.0 cm2": float(len(small)),
              "LVEF < 50 %": float((small.lv_ejection_fraction < 0.5).mean()),
              "mean gradient < 40 mmHg, all": float((small.doppler_mean_gradient_mmhg < 40).mean()),
              "mean gradient < 40 mmHg, LVEF >= 50 %":
                  float((preserved.doppler_mean_gradient_mmhg < 40).mean())}
    classes = small.flow_gradient_class.astype(str).value_counts(normalize=True)
    for name, share in classes.items():
        shares[f"class: {name}"] = float(share)
    return shares


AREA_BANDS = ((0.0, 1.0), (0.0, 0.6), (0.6, 0.8), (0.8, 1.0))  # cm2, [low, high)
FOUR_CLASSES = ("normal flow, high gradient", "low flow, high gradient",
                "normal flow, low gradient", "low flow, low gradient")


def four_classes(frame) -> list[str]:
    """Among members with LVEF >= 50 %, per area band: the shares of the four flow-gradient
    classes by SVi 35 mL/m2 and Doppler mean gradient 40 mmHg (docs/population.md)."""
    preserved = frame[frame.lv_ejection_fraction >= 0.5]
    lines = [f"{'area, cm2':<10} {'n':>5} " + " ".join(f"{c:>27}" for c in FOUR_CLASSES)]
    for low, high in AREA_BANDS:
        band = preserved[(preserved.area_cm2 >= low) & (preserved.area_cm2 < high)]
        if band.empty:
            continue
        normal_flow = band.stroke_volume_index_ml_m2 >= 35.0
        high_gradient = band.doppler_mean_gradient_mmhg >= 40.0
        shares = [(normal_flow & high_gradient).mean(), (~normal_flow & high_gradient).mean(),
                  (normal_flow & ~high_gradient).mean(), (~normal_flow & ~high_gradient).mean()]
        lines.append(f"{low:.1f}-{high:.1f}    {len(band):>5} "
                     + " ".join(f"{s:>27.0%}" for s in shares))
    return lines


def at_areas(frame, areas=(0.6, 0.8, 1.0), half_width=0.05) -> list[str]:
    """Doppler mean gradient and peak jet velocity (mean +- SD, median) of the members within
    half_width cm2 of each area."""
    lines = []
    for area in areas:
        near = frame[(frame.area_cm2 - area).abs() <= half_width]
        mg, v = near.doppler_mean_gradient_mmhg, near.ao_peak_velocity_m_s
        lines.append(f"  at {area:.1f} +- {half_width} cm2 (n = {len(near)}): mean gradient "
                     f"{mg.mean():.1f} +- {mg.std():.1f} (median {mg.median():.1f}) mmHg, "
                     f"jet velocity {v.mean():.2f} +- {v.std():.2f} m/s")
    return lines


def gradient_at_seas_flow(frame) -> str:
    """The model's Doppler mean gradient at the SEAS low-gradient table's flow and area,
    without its gradient criterion: members of EF >= 55 %, area 0.77-0.87 cm2 and SVi
    32-38 mL/m2 (the table: 26 +- 7 mmHg at 0.82 cm2 and 35.1 mL/m2)."""
    m = frame[(frame.lv_ejection_fraction >= 0.55) & frame.area_cm2.between(0.77, 0.87)
              & frame.stroke_volume_index_ml_m2.between(32.0, 38.0)]
    mg = m.doppler_mean_gradient_mmhg
    return (f"  at the SEAS table's flow and area (n = {len(m)}): mean gradient {mg.mean():.1f} "
            f"+- {mg.std():.1f} mmHg, {(mg > 40).mean():.0%} above 40; ejection time "
            f"{1000 * m.ejection_time_s.mean():.0f} ms, mean flow "
            f"{m.mean_systolic_flow_ml_s.mean():.0f} mL/s")


def median_gradient_by_area(frame, bins=np.linspace(0.3, 2.0, 18)):
    centres = 0.5 * (bins[1:] + bins[:-1])
    index = np.digitize(frame.area_cm2, bins) - 1
    medians = np.array([np.median(frame.doppler_mean_gradient_mmhg[index == i])
                        if np.any(index == i) else np.nan for i in range(centres.size)])
    return centres, medians


def area_at_40(centres, medians) -> float:
    """The area where the binned median gradient falls through 40 mmHg (linear)."""
    order = np.argsort(centres)
    c, m = centres[order], medians[order]
    above = np.flatnonzero((m[:-1] >= 40) & (m[1:] < 40))
    if above.size == 0:
        return float("nan")
    i = above[0]
    return float(c[i] + (40 - m[i]) * (c[i + 1] - c[i]) / (m[i + 1] - m[i]))


def report(path: str, label: str) -> None:
    frame = ok_members(path)
    print(f"\n== {label}: {path} ({len(frame)} members of status ok)")
    print("\n".join(baseline(frame)))
    for name, share in severe_shares(frame).items():
        print(f"  {name:<48} {share:.3g}" if share > 1 else f"  {name:<48} {share:.1%}")
    near_one = frame[(frame.area_cm2 > 0.95) & (frame.area_cm2 < 1.05)]
    centres, medians = median_gradient_by_area(frame)
    print(f"  median Doppler mean gradient at 0.95-1.05 cm2: "
          f"{near_one.doppler_mean_gradient_mmhg.median():.1f} mmHg (n = {len(near_one)}); "
          f"the median reaches 40 mmHg at {area_at_40(centres, medians):.2f} cm2")
    print("\n".join(at_areas(frame)))
    print(gradient_at_seas_flow(frame))
    print("  four flow-gradient classes at LVEF >= 50 %, by area band:")
    print("\n".join("  " + line for line in four_classes(frame)))


def against_targets(path: str, names: list[str]) -> None:
    """Each targets file's observables (less what the definition is not fitted to) in the
    cohort, unweighted: distance of the mean in target SDs and the SD ratio; then the
    effective sample size of the weights the cohort would need to meet them all."""
    from popsim.calibration.definition_run import fitting_targets
    from popsim.calibration.definition import effective_size, selected_rows
    from popsim.calibration.population import fit_population
    from popsim.calibration.targets import load_targets
    frame = popsim.read(path)
    target_sets = [fitting_targets(load_targets(name)) for name in names]
    fit = fit_population(frame, target_sets)
    print(f"\n== {path} against {', '.join(names)} (unweighted)")
    for r in fit.report.itertuples():
        ratio = "" if np.isnan(r.sd_ratio) else f"  SD ratio {r.cohort_sd / r.target_sd:.2f}"
        distance = abs(r.cohort_mean - r.target_mean) / r.target_sd if np.isfinite(
            r.target_sd) else abs(r.cohort_mean - r.target_mean)
        print(f"  {r.population[:40]:<40} {r.observable:<30} target {r.target_mean:7.3g} "
              f"cohort {r.cohort_mean:7.3g}  distance {distance:.2f}{ratio}")
    size, members = effective_size(fit, selected_rows(frame, target_sets))
    print(f"  weights to meet them: effective sample size {size:.0f} of {members} "
          f"({size / members:.0%})")


def gradient_panel(ax, frames, labels, colours) -> None:
    """Doppler mean gradient against area: the members, each cohort's median, the tables."""
    ax.scatter(frames[0].area_cm2, frames[0].doppler_mean_gradient_mmhg, s=3, alpha=0.25,
               color=colours[0], label=f"{labels[0]}: members")
    for frame, label, colour in zip(frames, labels, colours):
        centres, medians = median_gradient_by_area(frame)
        ax.plot(centres, medians, color=colour, lw=2, label=f"{label}: median")
    for area, gradient, text in GRADIENT_AT_AREA:
        ax.plot(area, gradient, "D", ms=7, label=text)
    ax.axhline(40, color="k", lw=0.6, ls=":")
    ax.axvline(1.0, color="k", lw=0.6, ls=":")
    ax.set(xlabel="aortic valve area, cm²", ylabel="Doppler mean gradient, mmHg",
           xlim=(0.2, 2.2), ylim=(0, 120), title="Gradient against area")
    ax.legend(fontsize=7)


def low_gradient_panel(ax, frames, labels, colours) -> None:
    """The share of low gradients among severe areas with a normal LVEF: tables, cohorts."""
    names = list(LOW_GRADIENT_SHARES)
    values = list(LOW_GRADIENT_SHARES.values())
    for frame, label in zip(frames, labels):
        names.append(label)
        values.append(severe_shares(frame)["mean gradient < 40 mmHg, LVEF >= 50 %"])
    ax.barh(names, values, color=["tab:orange"] * len(LOW_GRADIENT_SHARES) + colours)
    ax.set(xlabel="share with mean gradient < 40 mmHg", xlim=(0, 1),
           title="Low gradient among areas < 1.0 cm², LVEF ≥ 50%")
    ax.tick_params(axis="y", labelsize=7)


def grade_boxes(ax, frames, colours, values, references, ylabel: str, title: str) -> None:
    """Boxes of ``values(members)`` per grade for each cohort, beside the tables' mean +- sd
    (``references``: grade -> (mean, sd, label))."""
    for i, (frame, colour) in enumerate(zip(frames, colours)):
        data = [values(frame[frame.grade.astype(str) == g]) for g in GRADES]
        box = ax.boxplot(data, positions=np.arange(len(GRADES)) + (i - 0.5) * 0.35,
                         widths=0.3, patch_artist=True, showfliers=False)
        for patch in box["boxes"]:
            patch.set_facecolor(colour)
    for grade, (mean, sd, text) in references.items():
        x = GRADES.index(grade) + 0.3
        ax.errorbar(x, mean, yerr=sd, fmt="D", color="tab:orange", capsize=3)
        ax.annotate(text, (x, mean), fontsize=7, xytext=(4, 0), textcoords="offset points")
    ax.set_xticks(range(len(GRADES)), GRADES)
    ax.set(ylabel=ylabel, title=title)


def figure(paths: list[str], labels: list[str], out: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    colours = ["tab:blue", "tab:grey"]
    frames = [ok_members(p) for p in paths]
    gradient_panel(axes[0, 0], frames, labels, colours)
    low_gradient_panel(axes[0, 1], frames, labels, colours)
    grade_boxes(axes[1, 0], frames, colours, lambda f: f.ao_peak_velocity_m_s,
                VELOCITY_BY_GRADE, "peak jet velocity, m/s", "Jet velocity by grade")
    grade_boxes(axes[1, 1], frames, colours, lambda f: 1000 * f.ejection_time_s,
                {GRADES[0]: EJECTION_TIME_NONE}, "ejection time, ms", "Ejection time by grade")
    handles = [matplotlib.patches.Patch(color=c, label=lab) for c, lab in zip(colours, labels)]
    fig.legend(handles=handles, loc="lower center", ncol=2)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cohorts", nargs="+", help="cohort files: the default first")
    parser.add_argument("--labels", default="fitted default,nominal definition")
    parser.add_argument("--figure", type=Path)
    parser.add_argument("--targets", default="", help="targets files (names or paths, "
                        "comma-separated) to set the first cohort beside")
    args = parser.parse_args()
    labels = args.labels.split(",")[:len(args.cohorts)]
    for path, label in zip(args.cohorts, labels):
        report(path, label)
    for name in filter(None, args.targets.split(",")):
        against_targets(args.cohorts[0], [name])
    if args.figure:
        figure(args.cohorts, labels, args.figure)


if __name__ == "__main__":
    main()
