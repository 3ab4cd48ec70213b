# Plant parameters of the simulated EHA "mini motion package" (SI units, REP 103).
# ROS 2 parameter-file form: the "/**" key applies to every node that loads it
# (plant, estimator, controller), and the pure-Python core reads the same file.
# The paper takes its values from its reference [20], which is not available to us:
# every number here is our choice, justified in docs/model.md.
/**:
  ros__parameters:
    sample_period_s: 0.001          # controller / sensor sample period T
    plant:
      substeps: 10                  # RK4 substeps per sample period (0.1 ms each)
      piston_diameter_m: 0.032      # bore 32 mm
      rod_diameter_m: 0.016         # rod 16 mm
      half_stroke_m: 0.030          # stroke +-30 mm about mid-stroke (x = 0)
      dead_volume_m3: 5.0e-6        # per side, lines + pump port + fittings
      mass_kg: 40.0                 # piston + rod + equivalent load mass
      viscous_damping_n_s_per_m: 300.0
      coulomb_friction_n: 2.0
      friction_velocity_m_s: 0.001  # tanh smoothing of Coulomb friction
      spring_stiffness_n_per_m: 5000.0
      payload_force_n: 500.0        # constant load force opposing extension
      bulk_modulus_pa: 1.0e+9        # effective, with entrained air and hoses
      pump_displacement_m3_per_rad: 1.2732395e-7   # 0.8 cm^3/rev
      pump_speed_limit_rad_s: 300.0
      accumulator_pressure_pa: 3.0e+5
      check_valve_conductance_m3_per_s_pa: 1.5e-10 # pilot-operated check valves, fully open
      check_valve_crack_span_pa: 2.0e+4             # opening span of the check function
      pilot_open_pressure_pa: 4.0e+5                # pilot (opposite chamber) pressure to start opening
      pilot_open_span_pa: 1.0e+5                    # pilot pressure span to full opening
      relief_pressure_pa: 1.0e+7                    # 100 bar
      relief_conductance_m3_per_s_pa: 1.0e-10
      leakage_coefficient_m3_per_s_pa: 1.0e-13     # internal, head -> rod
      disturbance_bias_n: 0.0                      # zeta(t) = bias + amplitude * sin(2 pi f t)
      disturbance_amplitude_n: 0.2
      disturbance_frequency_hz: 0.7
      end_stop_stiffness_n_per_m: 1.0e+8           # contact beyond +-half stroke (steel stop + seals)
      end_stop_damping_n_s_per_m: 5.0e+4           # contact damping (zeta ~ 0.4 with the 40 kg mass)
      cavitation_pressure_pa: 2.0e+3               # chamber pressure floor (vapour / gas release), absolute
