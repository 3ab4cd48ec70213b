name: ramp
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: ramp, sensor: rod_pressure, onset_s: 6.0, duration_s: 12.0, rate: 1000.0, max_abs: 8000.0}
