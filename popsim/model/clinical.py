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
