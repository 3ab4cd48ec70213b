# Monte Carlo qualification campaign: 1200 runs, Latin hypercube over fault kind (fault-free runs
# included, for false alarms), magnitude, onset, sensor noise and quantisation, the reference and
# per-parameter plant mismatch (the simulated plant differs from the model the estimator uses).
name: monte_carlo
description: >-
  1200 runs of 8 s: LHS over fault kind (incl. fault-free), magnitude 50 Pa - 8 kPa (log), onset,
  rod- and head-side pressure noise up to 150 Pa (the gate's threshold is 50 Pa) with quantisation up to 20 Pa, reference amplitude/frequency/offset,
  and plant mismatch (pump displacement +-2 %, leakage x0.5-2, bulk modulus +-20 %, damping +-30 %).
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
  noise.pressures.amplitude: {range: [0.0, 150.0]}
  noise.pressures.quantization: {range: [0.0, 20.0]}
  reference.amplitude_m: {range: [0.005, 0.021]}
  reference.frequency_rad_s: {range: [0.5, 1.9]}
  reference.offset_m: {range: [-0.004, 0.004]}
uncertainty:
  pump_displacement_m3_per_rad: {scale: [0.98, 1.02]}
  leakage_coefficient_m3_per_s_pa: {scale: [0.5, 2.0]}
  bulk_modulus_pa: {scale: [0.8, 1.2]}
  viscous_damping_n_s_per_m: {scale: [0.7, 1.3]}
