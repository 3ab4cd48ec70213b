# Robustness: the simulated plant differs from the model that the estimator and controller use:
# pump displacement -2 % and internal leakage x2 (see paper_mismatch_plus.yaml for +2 %).
name: paper_mismatch
description: Eq. (39) rod-side fault; plant pump displacement -2 %, leakage x2 (model unchanged)
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: paper_eq39, sensor: rod_pressure}
plant_overrides:
  pump_displacement_m3_per_rad: {scale: 0.98}
  leakage_coefficient_m3_per_s_pa: {scale: 2.0}
