# The Eq. (39) fault on the HEAD-side pressure sensor.  With only the two pressures measured this
# is ill posed (synthesize_gains --faulty head_pressure refuses it: PBH margin ~1e-4).  With the
# position sensor added to the estimator's outputs (position then reaches the control law through the
# fault estimate) it is well posed; gains: config/uio_gains_head.yaml.
name: paper_head_fault
description: Eq. (39) fault on the head-side pressure sensor; estimator also reads position
duration_s: 25.0
reference: {amplitude_m: 0.02, frequency_rad_s: 1.25}
faults:
  - {kind: paper_eq39, sensor: head_pressure}
estimator:
  gains: uio_gains_head.yaml
  measured_outputs: [position, head_pressure, rod_pressure]
  faulty_sensors: [head_pressure]
  scaling: {position_m: 0.02, velocity_m_s: 0.025, head_pressure_pa: 1.0e+5, rod_pressure_pa: 1.0e+5,
            fault_pa: 1.0e+5, disturbance_n: 1.0}
