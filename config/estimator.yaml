# Design inputs of the unknown input observer (read by synthesize_gains and the estimator node).
# The gains themselves are in uio_gains.yaml, written by synthesize_gains.
estimator:
  ros__parameters:
    # Which sensors the estimator reads, and which may be faulty.  The default, a fault on the
    # rod-side pressure sensor with both pressures measured, is the well-posed configuration
    # (see docs/method.md "Which sensor may fail"); a head-side fault needs 'position' here.
    measured_outputs: [head_pressure, rod_pressure]
    faulty_sensors: [rod_pressure]
    design:
      lipschitz_phi: 0.02          # Lipschitz bound of dPhi in scaled coordinates (certificate)
      rho_max: 1.0                 # required spectral radius bound of N
      fault_weight: 1.0            # H-infinity performance weight on the fault estimate error
      state_weight: 0.0            # ... and on the state estimate error
      min_pbh_margin: 1.0e-3       # refuse configurations less observable than this
      operating_position_m: 0.0    # linearisation point (mid-stroke, at rest)
      scaling:                     # physical ranges used to scale the LMI (NOTES: mandatory)
        position_m: 0.02
        velocity_m_s: 0.025
        head_pressure_pa: 1.0e+5
        rod_pressure_pa: 1.0e+5
        fault_pa: 1.0e+4
        disturbance_n: 1.0
    calibration:
      threshold_margin: 3.0        # threshold_low = margin x largest fault-free filtered |r|
      threshold_floor_pa: 50.0     # ... but never below this
      filter_time_constant_s: 0.005
      release_time_constant_s: 0.2
      arm_after_s: 0.5             # alpha = 0 while the observer converges (and excluded from calibration)
