name: piecewise
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: piecewise, sensor: rod_pressure, onset_s: 6.0, duration_s: 12.0, points: [[0.0, 0.0], [1.0, 4000.0], [3.0, 4000.0], [4.0, 8000.0], [8.0, 8000.0], [10.0, 0.0]]}
