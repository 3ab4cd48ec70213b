# Monte Carlo qualification campaign: 1200 runs, Latin hypercube over fault kind (fault-free runs
# included, for false alarms), magnitude, onset, sensor noise and quantisation, the reference and
# per-parameter plant mismatch (the simulated plant differs from the model the estimator uses).
name: monte_carlo
description: >-
  1200 runs of 8 s: LHS over fault kind (incl. fault-free), magnitude 50 Pa - 8 kPa (log), onset,
  rod- and head-side pressure noise up to the envelope's +-2 kPa with quantisation up to the envelope's
  16-bit step (381 Pa), reference amplitude/frequency/offset inside the envelope, and plant mismatch
  drawn from the declared uncertainty (config/uncertainty.yaml).
seed: 7
base:
  duration_s: 8.0
  windows_s: [[0.0, 3.0], [3.0, 8.0]]
  reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
  faults:
    - {kind: bias, sensor: rod_pressure, onset_s: 3.0, magnitude: 3000.0}
sampling: {method: lhs, runs: 1200}
axes:
  fault.kind: {values: [none, bias, ramp, stuck, gain, noise, dropout, delay]}
  fault.magnitude: {range: [50.0, 8000.0], scale: log}
  fault.onset_s: {range: [1.0, 5.0]}
  noise.pressures.amplitude: {range: [0.0, 2000.0]}
  noise.pressures.quantization: {range: [0.0, 381.0]}
  reference.amplitude_m: {range: [0.005, 0.021]}
  reference.frequency_rad_s: {range: [0.5, 1.9]}
  reference.offset_m: {range: [-0.004, 0.004]}
uncertainty: config
