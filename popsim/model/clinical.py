"""The clinical columns a cohort table carries beside the summaries, as an echo report reads
them: name, unit and meaning, declared once (popsim.patient.echo computes them; the columns'
table and docs/columns.md list them)."""

from popsim.model.body import BSA_FORMULA

ECHO_COLUMNS = {
    "bsa_m2": ("m2", "body surface area, " + BSA_FORMULA),
    "stroke_volume_index_ml_m2": ("mL/m2", "forward stroke volume (ao_forward_volume_ml, as "
                                  "Doppler measures it in the outflow tract) / bsa_m2"),
    "lv_ejection_fraction": ("1", "(EDV - ESV) / EDV from the LV end-diastolic and "
                             "end-systolic volumes"),
    "ao_open_area_index_cm2_m2": ("cm2/m2", "ao_open_area_cm2 / bsa_m2"),
    "doppler_peak_gradient_mmhg": ("mmHg", "4 v_max^2 from the Doppler peak velocity "
                                   "ao_peak_velocity_m_s"),
    "ejection_time_s": ("s", "time with forward aortic flow (= ao_forward_time_s)"),
    "mean_systolic_flow_ml_s": ("mL/s", "stroke volume / ejection time (the Gorlin flow)"),
    "mean_forward_flow_ml_s": ("mL/s", "forward aortic volume / ejection time"),
    "peak_forward_flow_ml_s": ("mL/s", "maximum aortic flow (= ao_peak_flow_ml_s)"),
    "gorlin_area_cm2": ("cm2", "mean systolic flow / (44.3 sqrt(catheter mean gradient "
                        "ao_mean_gradient_mmhg))"),
    "energy_loss_coefficient_cm2": ("cm2", "EOA A_a / (A_a - EOA), EOA = ao_open_area_cm2, "
                                    "A_a the sinus cross-section pi d_sinus_ao^2 / 4"),
    "grade_by_area": ("", "mild (> 1.5 cm2), moderate (1.0-1.5) or severe (< 1.0) by "
                      "ao_open_area_cm2"),
    "grade_by_mean_gradient": ("", "mild (< 20 mmHg), moderate (20-40) or severe (>= 40) by "
                               "the Doppler mean gradient doppler_mean_gradient_mmhg"),
    "grade_by_peak_velocity": ("", "mild (< 3 m/s), moderate (3-4) or severe (>= 4) by the "
                               "Doppler peak velocity ao_peak_velocity_m_s"),
    "grades_disagree": ("", "the three grades are not all the same"),
    "flow_gradient_class": ("", "for a valve severe by area (ao_open_area_cm2 <= 1.0): "
                            "high-gradient (Doppler MG >= 40 mmHg or v_max >= 4 m/s), else "
                            "classical low-flow low-gradient (LVEF < 50%), paradoxical "
                            "low-flow low-gradient (LVEF >= 50%, SVi <= 35 mL/m2) or "
                            "normal-flow low-gradient (LVEF >= 50%, SVi > 35); empty for "
                            "other valves and where a measure it needs is missing"),
}

# The categories of the clinical columns that hold them, in order, declared once (the
# columns' table, popsim.read and popsim.patient.echo take them from here). A guideline grade:
# below the moderate threshold counts as mild (mild or none: the guidelines' tables start at
# mild), in the order of the cohort's grades (none < mild < moderate < severe < critical).
ECHO_GRADE_LEVELS = ("mild", "moderate", "severe")
# The flow-gradient classes of severe aortic stenosis in the order of the ACC/AHA 2020 stages
# (Table 13: D1 high-gradient, D2 classical low-flow low-gradient with reduced LVEF, D3
# paradoxical low-flow low-gradient with preserved LVEF), then the ESC/EACTS 2021 normal-flow
# low-gradient (section 5.1.1), which has no stage of its own
FLOW_GRADIENT_CLASSES = ("high-gradient", "classical low-flow low-gradient",
                         "paradoxical low-flow low-gradient", "normal-flow low-gradient")
# column -> its categories. A member may have none: a grade where its measure is NaN (a failed
# member), a class for a valve not severe by area or where a measure it needs is NaN (empty
# text in a table as computed, NaN in the categorical pandas reads)
ECHO_CATEGORIES = {
    "grade_by_area": ECHO_GRADE_LEVELS,
    "grade_by_mean_gradient": ECHO_GRADE_LEVELS,
    "grade_by_peak_velocity": ECHO_GRADE_LEVELS,
    "flow_gradient_class": FLOW_GRADIENT_CLASSES,
}
assert set(ECHO_CATEGORIES) <= set(ECHO_COLUMNS), "categories of an undeclared column"

# Patient-prosthesis mismatch after valve replacement, VARC-3 (Genereux et al., Eur Heart J
# 2021;42:1825-1857, as the Bern TAVR registry paper quotes it, PMC10654767): indexed
# effective orifice area thresholds [cm2/m2], the lower ones from a body-mass index of 30 kg/m2
PPM_LEVELS = ("none", "moderate", "severe")
# the families of prosthesis a catalogue may describe (cohorts/prostheses/)
PROSTHESIS_KINDS = ("balloon-expandable transcatheter", "self-expanding transcatheter",
                    "stented surgical")
PPM_OBESE_BMI = 30.0
PPM_THRESHOLDS = {False: (0.85, 0.65), True: (0.70, 0.55)}  # obese -> (moderate, severe)
PPM_SOURCE = ("VARC-3 (Genereux et al., Eur Heart J 2021;42:1825-1857; thresholds as quoted by "
              "the Bern TAVR registry, PMC10654767): moderate PPM EOAi <= 0.85 and severe <= "
              "0.65 cm2/m2; at BMI >= 30 kg/m2 moderate <= 0.70 and severe <= 0.55 cm2/m2")
HIGH_RESIDUAL_GRADIENT_MMHG = 20.0  # a mean gradient >= 20 mmHg after replacement (VARC-3)

# The measures a trial row holds after the implant, before it (pre_NAME) and as the change
# (change_NAME): name -> (unit, meaning)
TRIAL_PAIRED = {
    "doppler_mean_gradient_mmhg": ("mmHg", "Doppler mean gradient"),
    "ao_mean_gradient_mmhg": ("mmHg", "catheter mean gradient, LV to aorta"),
    "ao_peak_velocity_m_s": ("m/s", "jet velocity, the Doppler reading"),
    "doppler_velocity_index": ("1", "Doppler velocity index v_LVOT / v_jet: by continuity the "
                               "effective area over the outflow tract's, here the annulus's "
                               "pi d_base_ao^2 / 4 (the model has no outflow tract)"),
    "stroke_volume_ml": ("mL", "stroke volume"),
    "stroke_volume_index_ml_m2": ("mL/m2", "stroke volume index"),
    "lv_systolic_pressure_mmhg": ("mmHg", "LV systolic pressure"),
    "cardiac_output_l_min": ("L/min", "cardiac output"),
    "lv_ejection_fraction": ("1", "LV ejection fraction"),
}
