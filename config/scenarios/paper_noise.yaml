# paper.yaml plus uniform white noise on the faulty sensor (paper Section 3.3, Fig. 15).
name: paper_noise
description: Eq. (39) fault plus uniform white noise (+-1 kPa) on the rod-side pressure sensor
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: paper_eq39, sensor: rod_pressure}
sensor_noise:
  rod_pressure: {noise: uniform, amplitude: 1000.0, seed: 7}
