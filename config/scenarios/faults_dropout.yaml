name: dropout
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: dropout, sensor: rod_pressure, onset_s: 6.0, duration_s: 12.0, mode: hold, mean_on_s: 0.05, mean_off_s: 0.5, seed: 0}
