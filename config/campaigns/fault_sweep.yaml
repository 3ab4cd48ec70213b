# Every fault kind x magnitude x onset on the rod-side pressure sensor (the estimator's faulty
# channel), noise-free, nominal plant: a full grid (8 kinds x 6 magnitudes x 3 onsets = 144 runs).
name: fault_sweep
description: >-
  Full grid over fault kind x magnitude x onset on the rod-side pressure sensor, 10 s runs,
  noise-free and nominal model. Kinds without a magnitude (stuck, dropout, delay) repeat over it.
seed: 2
base:
  duration_s: 10.0
  windows_s: [[0.0, 2.0], [2.0, 10.0]]
  reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
  faults:
    - {kind: bias, sensor: rod_pressure, onset_s: 2.0, duration_s: 5.0, magnitude: 3000.0}
sampling: {method: grid}
axes:
  fault.kind: {values: [bias, ramp, stuck, gain, noise, dropout, delay, paper_eq39]}
  fault.magnitude: {values: [25.0, 50.0, 100.0, 500.0, 2000.0, 8000.0]}
  fault.onset_s: {values: [1.0, 2.5, 4.0]}
