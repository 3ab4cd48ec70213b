# The paper's experiment: Eq. (39) fault profile (as corrected in docs/method.md) on the
# rod-side pressure sensor, x_ref = 20 mm sin(1.25 t), 25 s.
name: paper
description: Eq. (39) pressure-sensor fault on the rod-side sensor, noise-free
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: paper_eq39, sensor: rod_pressure}
