"""Activation timing from heart rate: the calibration of the model's ejection share, the figure of
ejection time against heart rate, and the gradient-area sweep before and after
(docs/activation_timing.md).

    python research/activation_timing.py calibrate          # share(HR) on the paper's patient
    python research/activation_timing.py figure COHORT.parquet
    python research/activation_timing.py sweep              # the same patients, both timings
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from popsim.cohorts.grades import GRADES  # noqa: E402
from popsim.cohorts.spec import DEFAULT_SPEC, load_spec, parse_spec  # noqa: E402
from popsim import simulate  # noqa: E402
from popsim.virtual_cohort.request import CohortRequest  # noqa: E402
from popsim.virtual_cohort.run import run_to_parquet  # noqa: E402

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"
RATES = (50, 60, 70, 80, 90, 100, 110)


def ejection_time(rate, t1, relaxation):
    """The paper's patient (M3, no stenosis) at this heart rate with T1 [s] and
    T2 = T1 + relaxation T: its ejection time [s] in the last of 15 beats."""
    period = 60.0 / rate
    r = simulate("M3", 1, beats=15, sets={"heart_period": period,
                                               "t1_fraction": t1 / period,
                                               "t2_fraction": t1 / period + relaxation})
    return r.summary["ao_forward_time_s"]


def calibrate():
    """For each heart rate, the T1 at which the paper's patient ejects for the men's regression
    time (bisection), and the share LVET / T1; then the straight line through the shares."""
    timing = load_spec().timing
    shares = []
    for rate in RATES:
        target = float(timing.ejection_time_s(60.0 / rate, True))
        low, high = 0.15, 0.6
        for _ in range(16):
            mid = 0.5 * (low + high)
            if ejection_time(rate, mid, timing.relaxation_fraction) > target:
                high = mid
            else:
                low = mid
        shares.append(target / low)
        print(f"{rate:4d} beats/min: LVET {target * 1e3:.0f} ms at T1 = {low * 1e3:.0f} ms, "
              f"share {target / low:.3f}")
    slope, at_60 = np.polyfit(np.array(RATES) - 60.0, shares, 1)
    print(f"share(HR) = {at_60:.3f} + ({slope:.5f}) (HR - 60); largest misfit "
          f"{np.max(np.abs(at_60 + slope * (np.array(RATES) - 60.0) - shares)):.3f}")


def figure(path):
    """Ejection time against heart rate: members by grade, the regression for each sex."""
    frame = pd.read_parquet(path)
    frame = frame[frame.status == "ok"]
    rate = 60.0 / frame.heart_period
    timing = load_spec().timing
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for i, grade in enumerate(g for g in GRADES if g in set(frame.grade)):
        part = frame.grade == grade
        ax.scatter(rate[part], 1e3 * frame.ejection_time_s[part], s=5, alpha=0.5,
                   color=f"C{i}", label=grade)
    line = np.linspace(rate.min(), rate.max(), 50)
    for male, style, name in ((False, "--", "women"), (True, "-", "men")):
        ax.plot(line, 1e3 * timing.ejection_time_s(60.0 / line, male), "k" + style, lw=1.5,
                label=f"regression, {name} (Weissler 1968)")
    ax.set_xlabel("heart rate [beats/min]")
    ax.set_ylabel("ejection time [ms]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, markerscale=3)
    ax.set_title("Ejection time of cohort members against heart rate", fontsize=10)
    out = FIGURES / "ejection-time.png"
    fig.savefig(out, dpi=130, bbox_inches="tight")
    print(f"wrote {out}")


def without_timing(text):
    """The default definition with its [timing] tables left out (the paper's fractions)."""
    return text[:text.index("# Activation timing from the heart rate")]


def sweep(n=100, areas=(0.6, 0.75, 1.0, 1.25, 1.5, 2.0, 2.4), seed=5):
    """The same patients at the same areas under the paper's fractions and under the timing law:
    medians per area, and the figure of the medians."""
    text = DEFAULT_SPEC.read_text()
    tables = {}
    for label, spec in (("paper fractions", parse_spec(without_timing(text))),
                        ("timing law", parse_spec(text))):
        out = Path(f"/tmp/timing-sweep-{label.split()[0]}.parquet")
        run_to_parquet(CohortRequest(n=n, grade=None, areas=areas, seed=seed, spec=spec), out)
        frame = pd.read_parquet(out)
        frame = frame[frame.status == "ok"]
        frame["agree"] = ~frame.grades_disagree
        tables[label] = frame.groupby(frame.area_cm2.round(6)).agg(
            ejection_time_ms=("ejection_time_s", lambda x: 1e3 * x.median()),
            stroke_volume_ml=("stroke_volume_ml", "median"),
            mean_flow_ml_s=("mean_systolic_flow_ml_s", "median"),
            catheter_mg=("ao_mean_gradient_mmhg", "median"),
            doppler_mg=("doppler_mean_gradient_mmhg", "median"),
            v_max=("ao_peak_velocity_m_s", "median"),
            grades_agree=("agree", "mean"))
    for label, table in tables.items():
        print(f"\n{label} (n = {n} per area, seed {seed}):")
        print(table.round(3).to_string())
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for label, table in tables.items():
        style = "--" if label.startswith("paper") else "-"
        for ax, column, name in zip(axes, ("ejection_time_ms", "mean_flow_ml_s", "catheter_mg"),
                                    ("ejection time [ms]", "mean systolic flow [mL/s]",
                                     "catheter mean gradient [mmHg]")):
            ax.plot(table.index, table[column], style, marker="o", label=label)
            ax.set_xlabel("aortic opening area [cm²]")
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"The same {n} patients at each area (M3, seed {seed}): medians", fontsize=10)
    out = FIGURES / "timing-sweep.png"
    fig.savefig(out, dpi=130, bbox_inches="tight")
    print(f"wrote {out}")


if __name__ == "__main__":
    command = sys.argv[1] if len(sys.argv) > 1 else ""
    if command == "calibrate":
        calibrate()
    elif command == "figure":
        figure(sys.argv[2])
    elif command == "sweep":
        sweep()
    else:
        print(__doc__)
