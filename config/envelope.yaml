# The declared operating envelope (issue 10; docs/method.md section 11).  The estimator's certified
# region (config/estimator.yaml design.region) covers it with margins, the gate calibration
# (synthesize_gains) draws its fault-free Monte Carlo from it, and test/robustness runs its corners.
reference:                      # x_ref = offset + A sin(w t): |offset| + A <= max_position, A w <= max_speed
  max_position_m: 0.025         # of the 30 mm half stroke
  max_speed_m_s: 0.040          # ~85 % of the pump-limited speed
  min_amplitude_m: 0.002
  min_frequency_rad_s: 0.5
faults:                         # any fault kind on the faultable sensor of the configuration
  sensors: [rod_pressure, head_pressure]   # head_pressure only with position measured
  magnitude_scale: [0.1, 30.0]  # x the paper's Eq. (39) profile
noise:                          # per pressure sensor; position: up to position_std_m
  max_uniform_pa: 2000.0        # +- half-width
  max_gaussian_std_pa: 1000.0
  position_std_m: 1.0e-5
  min_quantization_bits: 16     # NARROWED from 12 bit: 12 bit over 250 bar is a 6.1 kPa step (docs/method.md 11)
  pressure_full_scale_pa: 2.5e+7
  position_full_scale_m: 0.070
