name: gain
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: gain, sensor: rod_pressure, onset_s: 6.0, duration_s: 12.0, gain: 0.98}
