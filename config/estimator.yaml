# Design inputs of the fault estimator (read by synthesize_gains and the estimator node).
# The gains themselves are in uio_gains.yaml, written by synthesize_gains.  docs/method.md.
estimator:
  ros__parameters:
    # Which sensors the estimator reads, and which may be faulty.  The default, a fault on the
    # rod-side pressure sensor with both pressures measured, is the well-posed configuration
    # (see docs/method.md "Which sensor may fail"); a head-side fault needs 'position' here.
    measured_outputs: [head_pressure, rod_pressure]
    faulty_sensors: [rod_pressure]
    design:
      rho_max: 0.9995              # e'Pe must contract at least this fast per sample at every grid point
      fault_weight: 1.0            # H2 weight on the fault-estimate error (scaled)
      state_weight: 1.0e-3         # ... and on the state-estimate error
      min_pbh_margin: 1.0e-3       # refuse configurations less observable than this
      operating_position_m: 0.0    # nominal point (analysis, rho_N of the certificate)
      fault_bandwidth_hz: 10.0     # fault-estimate bandwidth at the design noise (detection delay vs noise)
      noise_std:                   # design measurement noise (std) per sensor
        position_m: 1.0e-5
        head_pressure_pa: 1000.0
        rod_pressure_pa: 1000.0
      model_error_std:             # model error per sample on each state (how much the model is trusted)
        position_m: 1.0e-7
        velocity_m_s: 1.0e-5
        head_pressure_pa: 200.0
        rod_pressure_pa: 200.0
      region:                      # certified region: covers config/envelope.yaml with margins
        position_m: [-0.028, 0.028]
        velocity_m_s: [-0.045, 0.045]
        head_pressure_offset_pa: [-1.0e+5, 1.0e+5]   # from the steady-motion pressures (accelerations, load)
        rod_pressure_offset_pa: [-1.0e+4, 1.0e+4]
        design_points: [7, 7, 3, 3]                  # LMI grid (441 frozen Jacobians)
        verify_points: [14, 14, 5, 5]                # numpy check grid (4900 points, 11x denser)
      scaling:                     # physical ranges used to scale the LMI (NOTES: mandatory)
        position_m: 0.02
        velocity_m_s: 0.025
        head_pressure_pa: 1.0e+5
        rod_pressure_pa: 1.0e+5
        fault_pa: 1.0e+4
        disturbance_n: 1.0
    calibration:                   # Monte Carlo of fault-free runs (core/calibration.py)
      runs: 200                    # half noise-free (model uncertainty), half with noise + uncertainty
      duration_s: 6.0
      threshold_margin: 1.0        # threshold_low = margin x the (1 - false_alarm_target) quantile of the noise-free gate levels
      threshold_floor_pa: 100.0    # ... but never below this
      threshold_high_ratio: 1.5    # alpha = 1 at this x threshold_low (a steeper ramp compensates sooner)
      noise_multiplier: 6.0        # + this x (fault-estimate noise std measured before arming)
      false_alarm_target: 0.001    # fraction of armed fault-free samples with alpha > 0 (issue: <= 1 %)
      filter_time_constant_s: 0.005
      release_time_constant_s: 0.2
      arm_after_s: 0.5             # alpha = 0 while the observer converges
      baseline_window_s: 0.3       # healthy baseline and noise level measured over the last 0.3 s before arming
      monitor_margin: 5.0          # divergence bound = margin x the largest healthy innovation ...
      monitor_floor_pa: 2.0e+4     # ... never below 0.2 bar
      monitor_samples: 20          # ... held for this many consecutive samples
