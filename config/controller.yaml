# Controller: reference generator, pressure-based position control, fault compensation.
controller:
  ros__parameters:
    mode: pressure                 # pressure (paper) | position (comparison only)
    ftc_enabled: true              # compensate y_c = y - alpha * fhat
    reference:                     # x_ref = offset + amplitude sin(frequency t)   (paper Eq. 38)
      amplitude_m: 0.02
      frequency_rad_s: 1.25
      offset_m: 0.0
    gains:
      force_p_rad_s_per_n: 0.1               # unfiltered load-force feedback (damps the 120 Hz mode)
      force_lowpass_gain_rad_s_per_n: 5.0    # low-passed load-force feedback (position stiffness)
      force_lowpass_cutoff_rad_s: 5.0
      position_p_per_s: 20.0                 # position mode only
