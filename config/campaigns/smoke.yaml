# Smoke campaign (CI): 20 short runs, every fault kind, noise and model uncertainty, Latin hypercube.
name: smoke
description: CI smoke test of the campaign machinery (20 runs of 6 s, LHS over kind, magnitude, noise, model).
seed: 1
base:
  duration_s: 6.0
  windows_s: [[0.0, 2.0], [2.0, 6.0]]
  reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
  faults:
    - {kind: bias, sensor: rod_pressure, onset_s: 2.0, magnitude: 3000.0}
sampling: {method: lhs, runs: 20}
axes:
  fault.kind: {values: [none, bias, ramp, stuck, gain, noise, dropout, delay]}
  fault.magnitude: {range: [200.0, 8000.0]}
  noise.rod_pressure.amplitude: {range: [0.0, 200.0]}
  reference.amplitude_m: {range: [0.01, 0.025]}
uncertainty:
  pump_displacement_m3_per_rad: {scale: [0.99, 1.01]}
  leakage_coefficient_m3_per_s_pa: {scale: [0.5, 2.0]}
