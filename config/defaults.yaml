# Tuned defaults of every node, generated from the parameter specs by
# python -m circhyd_ros.cli.write_defaults config/defaults.yaml (do not edit by hand).
# Load with: ros2 run circhyd_ros <node> --ros-args --params-file config/defaults.yaml
# or: circhyd run --params-file config/defaults.yaml
/**/plant_sim:
  ros__parameters:
    joint_name: hip_joint  # Joint name in the JointState messages (measured_joint_states, joint_states, reference); messages without this joint are dropped. Read-only: changed on one node while running, that node would drop every message of the others (the loop stops); set it for all nodes at start-up (run_experiment --joint-name)
    lockstep: false  # Lock-step simulated time: advance one sample only when the command answering the last one has arrived, apply it at sample time + timing.computation_delay and publish /clock (the other nodes then use use_sim_time). false: wall-clock timer, command applied from its measured arrival
    lockstep_timeout: 1.0  # Lock-step: wall time to wait for the command answering a sample before proceeding with the valve at null (each timeout is counted and logged) [s]
    clock_period: 0.01  # Lock-step: simulated time between two /clock messages, rounded to whole samples (up to timing.sample_period: every sample). Each /clock costs every use_sim_time node a message and a Python callback, which at every sample slows the lock-step graph markedly (benchmarks/bench_graph.py prints both); the nodes' now() steps by this much, the loop itself runs on the message stamps [s]
    diagnostics_period: 1.0  # Period of the node's report on /diagnostics (diagnostic_msgs/DiagnosticArray: loop rate, missed deadlines, rejected inputs by reason, watchdog state); 0 = no report [s]
    invalid_command_policy: hold  # What a non-finite valve command (NaN, +-inf) is replaced by: hold = the last valid command, null = 0 V; either way it is counted and does not feed the command watchdog, so a stream of them nulls the valve after command_timeout
    command_timeout: 0.01  # Real time: with no valid valve command for this long the valve goes to null (0 V) until commands return (counted, reported on /diagnostics); checked on a thread of its own, not the executor's; at most 0.05 s, the drift bound of docs/faults.md [s]
    command_resume_samples: 3  # Real time: after the command watchdog tripped, the valve stays at null until valid commands have answered this many consecutive samples, so that a straggler of a dead controller (a command delivered late, or a burst of queued ones within one sample) does not move it; 1 = the first valid command resumes
    multiple_writers_policy: 'null'  # With more than one valve_command writer matched and more than one of them writing: null = valve at null (0 V) until only one writes (default: the plant cannot tell which writer is the controller), report = commands obeyed; ERROR on /diagnostics either way
    realtime_priority: 0  # Real-time scheduling of the node's process: SCHED_FIFO at this priority for all its threads (the 1 kHz timers, the executor, DDS), applied at start-up; 0 = the normal scheduler. Needs CAP_SYS_NICE or an rtprio limit (limits.conf); if refused, a warning and normal scheduling
    timing:
      sample_period: 0.001  # Sample period of plant, filter and controller [s]
      computation_delay: 0.0002  # Time from a sample to the instant its command acts on the valve (lock-step and pure core; real time uses the measured arrival). Only the plant uses it; the filter and the controller declare it too, so that one timing.* block fits every node [s]
    plant:
      supply_pressure: 4000000.0  # Supply pressure P_s (Table 2) [Pa]
      tank_pressure: 0.0  # Return line pressure P_t (zero in the paper) [Pa]
      bulk_modulus: 745000000.0  # Effective bulk modulus beta_e (Table 2) [Pa]
      viscous_damping: 600.0  # Viscous damping B_t of (7); torque B_t R^2 dtheta (Table 2) [N/(m/s)]
      inertia: 0.06  # Inertia J_l of piston rod and links without payload (Table 2) [kg*m^2]
      area_1: 0.00024  # Effective ram area A_1, chamber 1 (Table 2) [m^2]
      area_2: 0.00049  # Effective ram area A_2, chamber 2 (Table 2); ratio eps = A_2/A_1 (2) [m^2]
      volume_1: 2.093e-05  # Volume V_10 of chamber 1 and its line at theta = 0 (Table 2) [m^3]
      volume_2: 6.969e-05  # Volume V_20 of chamber 2 and its line at theta = 0 (Table 2) [m^3]
      valve_gain: 0.000126  # Servo amplifier and valve gain K_v of (8), x_v = K_v u (Table 2) [m/V]
      flow_gain: 0.342  # Flow gain K_q0 of (4) at P_l = 0 (Table 2); sets C_d*w of the orifice law (1) [m^2/s]
      flow_pressure_coefficient: 4.8e-12  # Flow-pressure coefficient K_c0 of (4) (Table 2); used by the reduced model (9) only: the orifice law (1) has its own x_v-dependent K_c [m^3/(Pa*s)]
      curvature_radius: 0.0635  # Curvature radius R of the piston rod. Not given by the paper: Table 3's phi_1 and phi_2 follow from Table 2 only for R = 63-64 mm [m]
      oil_density: 850.0  # Oil density rho of (1); not in the paper, mineral oil ISO VG 32-46 [kg/m^3]
      internal_leakage: 2.0e-14  # Internal (cross-piston) leakage coefficient C_i of (5); not in the paper, a tight seal (the paper calls leakage insignificant): about 2 ml/min at 1.8 MPa [m^3/(Pa*s)]
      external_leakage: 1.0e-15  # External leakage coefficient C_e of (5); not in the paper [m^3/(Pa*s)]
      orifice_transition_pressure: 10000.0  # Pressure drop below which the square-root orifice law (1) turns smoothly linear (laminar), keeping its slope finite at zero drop [Pa]
      valve_limit: 10.0  # Valve input saturation |u| <= limit [V]
      servo_valve_dynamics: false  # Model the servo valve as second order instead of (8)'s static gain
      servo_valve_bandwidth_hz: 100.0  # Servo valve natural frequency [Hz]
      servo_valve_damping: 0.7  # Servo valve damping ratio
      payload_mass_kg: 0.0  # Payload mass m (Case 2 of Sec. IV: 10 kg) [kg]
      payload_lever_arm: 0.2  # Distance l from the joint axis to the payload's centre of mass; not in the paper. Adds gravity torque m g l sin(theta) and inertia m l^2 [m]
      gravity: 9.81  # Gravitational acceleration [m/s^2]
      disturbance_torque: 0.0  # Constant external disturbance torque in T_l of (7) [N*m]
      disturbance_amplitude: 0.0  # Amplitude of a sinusoidal disturbance torque in T_l [N*m]
      disturbance_frequency_hz: 0.0  # Frequency of the sinusoidal disturbance torque [Hz]
      coulomb_friction: 0.0  # Coulomb friction torque (optional; 0 = off) [N*m]
      static_friction: 0.0  # Static (breakaway) friction torque of the Stribeck curve; at most the Coulomb value means no Stribeck hump [N*m]
      stribeck_velocity: 0.05  # Stribeck velocity [rad/s]
      friction_smoothing_velocity: 0.01  # Velocity over which friction turns from -F to +F (tanh), for a non-stiff integration [rad/s]
      end_stop_min: -1.0472  # Lower mechanical end stop [rad]
      end_stop_max: 1.0472  # Upper mechanical end stop [rad]
      end_stop_stiffness: 20000.0  # End-stop contact stiffness [N*m/rad]
      end_stop_damping: 50.0  # End-stop contact damping [N*m*s/rad]
      initial_angle: 0.0  # Joint angle at start (at rest, pressures balanced) [rad]
      substeps: 5  # RK4 sub-steps per sample; the command switches on a sub-step boundary
    sensor:
      adc_bits: 16  # A/D resolution over the sensor range [bit]
      range_min: -3.141592653589793  # Lowest angle the sensor reads [rad]
      range_max: 3.141592653589793  # Highest angle the sensor reads [rad]
      noise_std: 5.0e-05  # Standard deviation of white sensor noise before quantization [rad]
      seed: 1  # Seed of the sensor noise generator
/**/angle_filter:
  ros__parameters:
    joint_name: hip_joint  # Joint name in the JointState messages (measured_joint_states, joint_states, reference); messages without this joint are dropped. Read-only: changed on one node while running, that node would drop every message of the others (the loop stops); set it for all nodes at start-up (run_experiment --joint-name)
    max_missed_samples: 5  # Stamp checks of the input: a stamp up to this many missed samples after the last accepted one is a gap that is bridged (the missed readings interpolated linearly, the estimator advanced once per sample); a longer jump re-initialises the estimator; a stamp repeating the last (within half a sample period) or earlier than it is dropped, unless more than this many consecutive messages are earlier (the source restarted: the estimator is re-initialised) [samples]
    position_min: -3.141592653589793  # Plausibility check: a reading below this angle is not a joint angle (a faulty sensor or message) and is dropped (rejected.out_of_range); by default the sensor's own range [rad]
    position_max: 3.141592653589793  # Plausibility check: a reading above this angle is dropped (rejected.out_of_range) [rad]
    diagnostics_period: 1.0  # Period of the node's report on /diagnostics (diagnostic_msgs/DiagnosticArray: loop rate, missed deadlines, rejected inputs by reason, watchdog state); 0 = no report [s]
    realtime_priority: 0  # Real-time scheduling of the node's process: SCHED_FIFO at this priority for all its threads (the 1 kHz timers, the executor, DDS), applied at start-up; 0 = the normal scheduler. Needs CAP_SYS_NICE or an rtprio limit (limits.conf); if refused, a warning and normal scheduling
    timing:
      sample_period: 0.001  # Sample period of plant, filter and controller [s]
      computation_delay: 0.0002  # Time from a sample to the instant its command acts on the valve (lock-step and pure core; real time uses the measured arrival). Only the plant uses it; the filter and the controller declare it too, so that one timing.* block fits every node [s]
    filter:
      method: tracking  # tracking: linear third-order tracking filter; levant: robust exact differentiator
      bandwidth_hz: 90.0  # Tracking filter: its three poles at this frequency [Hz]
      levant_lipschitz: 30.0  # Levant differentiator: bound L on the third derivative of the angle [rad/s^3]
      levant_substeps: 10  # Levant differentiator: Euler sub-steps per sample
/**/controller:
  ros__parameters:
    law: afsmc  # Control law: pid, smc (exponential reaching), asmc (16), afsmc (25)
    autostart: true  # Lifecycle: configure and activate at start-up, so that the node controls at once (ros2 run, run_experiment); false: it starts unconfigured and publishes nothing until `ros2 lifecycle set <node> configure` (then 0 V on valve_command at every estimate, disarmed) and `activate` (controlling); docs/protocol.md, Lifecycle
    joint_name: hip_joint  # Joint name in the JointState messages (measured_joint_states, joint_states, reference); messages without this joint are dropped. Read-only: changed on one node while running, that node would drop every message of the others (the loop stops); set it for all nodes at start-up (run_experiment --joint-name)
    estimate_timeout: 0.005  # Watchdog: with no valid joint_states for this long the controller publishes 0 V on valve_command (again every half timeout; the check timer restarts at every estimate, so it only runs once they stop) until estimates return, then resumes with the law's sample-to-sample memory cleared (phi_hat kept). Measured on the steady clock, or on sim time when use_sim_time is true at start-up (lock-step: never trips while the plant waits for commands); at most 0.05 s, the drift bound of docs/faults.md [s]
    resume_ramp_time: 0.05  # Re-engagement after the estimate watchdog tripped: the published command is the law's output scaled from 0 to 1 linearly over this time (estimate stamps) from the first estimate back, so that a tracking error grown during the outage is not answered by a step; 0 = no ramp [s]
    max_missed_samples: 5  # Stamp checks of the input: a stamp up to this many missed samples after the last accepted one is a gap that the law treats as consecutive samples (the reference still follows the stamp); a longer jump first clears the law's sample-to-sample memory (phi_hat kept); a stamp repeating the last (within half a sample period) or earlier than it is dropped, unless more than this many consecutive messages are earlier (the source restarted: the reference restarts from that stamp and the law is reset, phi_hat included) [samples]
    position_min: -1.1472  # Plausibility: an estimate x1 below this is not the joint's (default: plant.end_stop_min of PlantParameters() minus 0.1 rad) and is dropped (rejected.implausible) [rad]
    position_max: 1.1472  # Plausibility: an estimate x1 above this is dropped (default: plant.end_stop_max plus 0.1 rad) [rad]
    velocity_limit: 84.8  # Plausibility: an estimate |x2| above this is dropped (rejected.implausible); default 3 x the no-load velocity at full valve of (4)/(5), K_q0 K_v u_max / (A_1 R), of PlantParameters() [rad/s]
    acceleration_limit: 3048.0  # Plausibility: an estimate |x3| above this is dropped (rejected.implausible); default 3 x P_s A_1 R / J_l of PlantParameters() (full supply pressure on the ram, no payload) [rad/s^2]
    stamp_tolerance: 1.0  # An estimate stamped further than this from the node's clock (sim time under use_sim_time, which lags the stamps by up to plant_sim's clock_period: keep it above that) is dropped (rejected.stamp_implausible), so that a far-future or far-past stamp cannot take over the stamp sequence [s]
    diagnostics_period: 1.0  # Period of the node's report on /diagnostics (diagnostic_msgs/DiagnosticArray: loop rate, missed deadlines, rejected inputs by reason, watchdog state); 0 = no report [s]
    realtime_priority: 0  # Real-time scheduling of the node's process: SCHED_FIFO at this priority for all its threads (the 1 kHz timers, the executor, DDS), applied at start-up; 0 = the normal scheduler. Needs CAP_SYS_NICE or an rtprio limit (limits.conf); if refused, a warning and normal scheduling
    timing:
      sample_period: 0.001  # Sample period of plant, filter and controller [s]
      computation_delay: 0.0002  # Time from a sample to the instant its command acts on the valve (lock-step and pure core; real time uses the measured arrival). Only the plant uses it; the filter and the controller declare it too, so that one timing.* block fits every node [s]
    plant:
      valve_limit: 10.0  # Valve input saturation |u| <= limit [V]
    reference:
      kind: sine  # sine: the paper's 20 deg sin(pi t / 2); step: smooth step; gait: hip gait-like periodic; sines: sum of sines
      amplitude_deg: 20.0  # sine: amplitude [deg]
      frequency_hz: 0.25  # sine: frequency (pi/2 rad/s is 0.25 Hz) [Hz]
      offset_deg: 0.0  # Offset added to every trajectory [deg]
      step_from_deg: 0.0  # step: start angle [deg]
      step_to_deg: 20.0  # step: end angle [deg]
      step_start: 1.0  # step: time the step begins [s]
      step_duration: 1.0  # step: rise time (7th-order polynomial, smooth to jerk) [s]
      gait_period: 1.2  # gait: stride period [s]
      gait_scale: 1.0  # gait: scale of the hip flexion curve (1 = about -10..+25 deg)
      sines_amplitudes_deg: [10.0, 5.0]  # sines: amplitudes, each 0.0 to 60.0 [deg]
      sines_frequencies_hz: [0.2, 0.7]  # sines: frequencies, each 0.0 to 20.0 [Hz]
      sines_phases: [0.0, 0.0]  # sines: phases [rad]
      rejoin_time: 0.5  # Rejoin: when the controller starts, or resumes after a fault, with its estimate more than rejoin_threshold_deg off the reference, the reference it tracks (and publishes) starts at the estimated angle and blends into theta_d over this time (the offset a 7th-order smooth step, C3), or longer as rejoin_velocity requires; 0 = off (the joint is pulled back at once) [s]
      rejoin_velocity: 1.0  # Rejoin: the blend is stretched so that the angle offset fades at most at this speed [rad/s]
      rejoin_threshold_deg: 1.0  # Rejoin: an estimate within this of theta_d is joined directly (no blend) [deg]
    pid:
      kp: 4.0  # Proportional gain [V/rad]
      ki: 500.0  # Integral gain [V/(rad*s)]
      kd: 0.0  # Derivative gain [V*s/rad]
      derivative_time_constant: 0.002  # First-order filter on the derivative term [s]
      output_limit: 10.0  # Output clamp; the integrator stops while clamped (anti-windup) [V]
    smc:
      c1: 20000.0  # Sliding surface (11) coefficient c_1 [1/s^2]
      c2: 150.0  # Sliding surface (11) coefficient c_2 [1/s]
      integral_gain: 0.0  # c_0 of an integral term c_0 int(e_1) dt added to the sliding surface (11) (frozen while the valve is clamped); needs c_0 < c_1 c_2 (Hurwitz). 0 gives (11) as printed [1/s^3]
      desired_compensation: false  # Desired compensation (Sadegh and Horowitz): phi_2, phi_3 of (14) multiply dtheta_d, d2theta_d instead of x2, x3, and the adaptation (19) uses the regressor (d3theta_d, dtheta_d, d2theta_d), free of the sensor noise x2, x3 carry. false gives (14), (19) as printed
      switching_gain: 0.0025  # Switching gain eta_s of (15); must exceed the bound D of d_t [V]
      boundary_layer: 34.0  # Boundary layer thickness sigma of (24); 0 gives sgn(s) of (15) [rad/s^2]
      phi_1_initial: 1.1e-06  # phi_1 of (9) used by (14) (the estimate at start when adaptive; Table 3: 1.1e-6) [V*s^3/rad]
      phi_2_initial: 0.3  # phi_2 of (9) used by (14) (the estimate at start when adaptive; Table 3: 0.37) [V*s/rad]
      phi_3_initial: 0.00048  # phi_3 of (9) used by (14) (the estimate at start when adaptive); Table 2 implies 4.8e-4, Table 3 prints 9.6e-3 [V*s^2/rad]
      proportional_gain: 0.001  # Proportional gain k_s of the approaching term (15) [V*s^2/rad]
    asmc:
      c1: 37000.0  # Sliding surface (11) coefficient c_1 [1/s^2]
      c2: 105.0  # Sliding surface (11) coefficient c_2 [1/s]
      integral_gain: 0.0  # c_0 of an integral term c_0 int(e_1) dt added to the sliding surface (11) (frozen while the valve is clamped); needs c_0 < c_1 c_2 (Hurwitz). 0 gives (11) as printed [1/s^3]
      desired_compensation: false  # Desired compensation (Sadegh and Horowitz): phi_2, phi_3 of (14) multiply dtheta_d, d2theta_d instead of x2, x3, and the adaptation (19) uses the regressor (d3theta_d, dtheta_d, d2theta_d), free of the sensor noise x2, x3 carry. false gives (14), (19) as printed
      switching_gain: 0.0025  # Switching gain eta_s of (15); must exceed the bound D of d_t [V]
      boundary_layer: 34.0  # Boundary layer thickness sigma of (24); 0 gives sgn(s) of (15) [rad/s^2]
      phi_1_initial: 1.1e-06  # phi_1 of (9) used by (14) (the estimate at start when adaptive; Table 3: 1.1e-6) [V*s^3/rad]
      phi_2_initial: 0.34  # phi_2 of (9) used by (14) (the estimate at start when adaptive; Table 3: 0.37) [V*s/rad]
      phi_3_initial: 0.00048  # phi_3 of (9) used by (14) (the estimate at start when adaptive); Table 2 implies 4.8e-4, Table 3 prints 9.6e-3 [V*s^2/rad]
      gamma_1: 1.0e-11  # Adaptation rate gamma_1 of (19)
      gamma_2: 3.0e-05  # Adaptation rate gamma_2 of (19)
      gamma_3: 2.3e-11  # Adaptation rate gamma_3 of (19)
      phi_1_min: 5.3e-07  # Projection (21) lower bound of phi_1 [V*s^3/rad]
      phi_1_max: 2.9e-05  # Projection (21) upper bound of phi_1 [V*s^3/rad]
      phi_2_min: 0.32  # Projection (21) lower bound of phi_2 [V*s/rad]
      phi_2_max: 0.46  # Projection (21) upper bound of phi_2 [V*s/rad]
      phi_3_min: 0.00029  # Projection (21) lower bound of phi_3 [V*s^2/rad]
      phi_3_max: 0.0078  # Projection (21) upper bound of phi_3 [V*s^2/rad]
      adaptation_dead_zone: 100.0  # Adapt on s_delta = s - delta sat(s/delta) instead of s (Slotine's boundary-layer dead zone): sensor noise in e3 enters both s and the phi_1 regressor, so (19) on s alone drifts phi_hat (bias ~ c2 <e3 noise^2>); 0 gives the paper's law exactly [rad/s^2]
      adaptation_filter_hz: 50.0  # Cut-off of one first-order low-pass applied alike to s and the regressors of (19) before their product, so that the sensor noise both carry (through e3) does not bias phi_hat; 0 = (19) as printed [Hz]
      sigma_modification: 0.0  # sigma-modification (Ioannou): leakage -sigma (phi_hat - phi(0)) added to (19), bounding phi_hat without persistent excitation; 0 gives (19) as printed [1/s]
      e_modification: 0.001  # e-modification (Narendra): leakage -nu |s| (phi_hat - phi(0)) added to (19), vanishing with s; 0 gives (19) as printed [s/rad]
      composite_gain: 0.0  # kappa of composite adaptation (Slotine and Li): the prediction error of (9) on signals filtered alike (prediction_filter_hz) enters (19) as -gamma_i kappa (R phi_hat - Q)_i (instantaneously w_i eps / m), so that phi_hat identifies the plant on an exciting trajectory; 0 gives (19) as printed [rad/(s^2*V)]
      prediction_normalization: 1.0e-06  # nu of the normalisation 1 + nu |W_f|^2 of the composite term (W_f: filtered d3theta, dtheta, d2theta of (9)) [s^6/rad^2]
      prediction_filter_hz: 10.0  # Cut-off of the fourth-order low-pass H applied alike to u and x1 for the composite term (its regressors are p^3 H x1, p H x1, p^2 H x1) [Hz]
      prediction_memory: 2.0  # Time constant of the means R of w w^T / m and Q of w u_f / m in the composite term (Kreisselmeier's integral cost: the estimate follows the whole recent excitation, not the instant's); 0 gives the instantaneous kappa w eps / m [s]
      prediction_disturbance_gain: 0.0  # Adaptation rate gamma_d of d_hat_0 + d_hat_1 sin(x1), the estimate of d_t of (9) (constant load, payload gravity of (7)) inside the composite term's prediction error (not used in (14)); 0 leaves d_t out of the prediction [V*s/rad]
      proportional_gain: 0.0006  # Proportional gain k_s of the approaching term (15) [V*s^2/rad]
    afsmc:
      c1: 23900.0  # Sliding surface (11) coefficient c_1 [1/s^2]
      c2: 86.7  # Sliding surface (11) coefficient c_2 [1/s]
      integral_gain: 28000.0  # c_0 of an integral term c_0 int(e_1) dt added to the sliding surface (11) (frozen while the valve is clamped); needs c_0 < c_1 c_2 (Hurwitz). 0 gives (11) as printed [1/s^3]
      desired_compensation: false  # Desired compensation (Sadegh and Horowitz): phi_2, phi_3 of (14) multiply dtheta_d, d2theta_d instead of x2, x3, and the adaptation (19) uses the regressor (d3theta_d, dtheta_d, d2theta_d), free of the sensor noise x2, x3 carry. false gives (14), (19) as printed
      switching_gain: 0.0025  # Switching gain eta_s of (15); must exceed the bound D of d_t [V]
      boundary_layer: 10.9  # Boundary layer thickness sigma of (24); 0 gives sgn(s) of (15) [rad/s^2]
      phi_1_initial: 1.1e-06  # phi_1 of (9) used by (14) (the estimate at start when adaptive; Table 3: 1.1e-6) [V*s^3/rad]
      phi_2_initial: 0.34  # phi_2 of (9) used by (14) (the estimate at start when adaptive; Table 3: 0.37) [V*s/rad]
      phi_3_initial: 0.00048  # phi_3 of (9) used by (14) (the estimate at start when adaptive); Table 2 implies 4.8e-4, Table 3 prints 9.6e-3 [V*s^2/rad]
      gamma_1: 2.14e-11  # Adaptation rate gamma_1 of (19)
      gamma_2: 0.000626  # Adaptation rate gamma_2 of (19)
      gamma_3: 2.98e-10  # Adaptation rate gamma_3 of (19)
      phi_1_min: 5.3e-07  # Projection (21) lower bound of phi_1 [V*s^3/rad]
      phi_1_max: 2.9e-05  # Projection (21) upper bound of phi_1 [V*s^3/rad]
      phi_2_min: 0.32  # Projection (21) lower bound of phi_2 [V*s/rad]
      phi_2_max: 0.46  # Projection (21) upper bound of phi_2 [V*s/rad]
      phi_3_min: 0.00029  # Projection (21) lower bound of phi_3 [V*s^2/rad]
      phi_3_max: 0.0078  # Projection (21) upper bound of phi_3 [V*s^2/rad]
      adaptation_dead_zone: 35.8  # Adapt on s_delta = s - delta sat(s/delta) instead of s (Slotine's boundary-layer dead zone): sensor noise in e3 enters both s and the phi_1 regressor, so (19) on s alone drifts phi_hat (bias ~ c2 <e3 noise^2>); 0 gives the paper's law exactly [rad/s^2]
      adaptation_filter_hz: 17.1  # Cut-off of one first-order low-pass applied alike to s and the regressors of (19) before their product, so that the sensor noise both carry (through e3) does not bias phi_hat; 0 = (19) as printed [Hz]
      sigma_modification: 0.0  # sigma-modification (Ioannou): leakage -sigma (phi_hat - phi(0)) added to (19), bounding phi_hat without persistent excitation; 0 gives (19) as printed [1/s]
      e_modification: 0.000355  # e-modification (Narendra): leakage -nu |s| (phi_hat - phi(0)) added to (19), vanishing with s; 0 gives (19) as printed [s/rad]
      composite_gain: 0.0  # kappa of composite adaptation (Slotine and Li): the prediction error of (9) on signals filtered alike (prediction_filter_hz) enters (19) as -gamma_i kappa (R phi_hat - Q)_i (instantaneously w_i eps / m), so that phi_hat identifies the plant on an exciting trajectory; 0 gives (19) as printed [rad/(s^2*V)]
      prediction_normalization: 1.0e-06  # nu of the normalisation 1 + nu |W_f|^2 of the composite term (W_f: filtered d3theta, dtheta, d2theta of (9)) [s^6/rad^2]
      prediction_filter_hz: 10.0  # Cut-off of the fourth-order low-pass H applied alike to u and x1 for the composite term (its regressors are p^3 H x1, p H x1, p^2 H x1) [Hz]
      prediction_memory: 2.0  # Time constant of the means R of w w^T / m and Q of w u_f / m in the composite term (Kreisselmeier's integral cost: the estimate follows the whole recent excitation, not the instant's); 0 gives the instantaneous kappa w eps / m [s]
      prediction_disturbance_gain: 0.0  # Adaptation rate gamma_d of d_hat_0 + d_hat_1 sin(x1), the estimate of d_t of (9) (constant load, payload gravity of (7)) inside the composite term's prediction error (not used in (14)); 0 leaves d_t out of the prediction [V*s/rad]
      sliding_surface_scale: 150.0  # s that maps to 1 on the normalized fuzzy input axis (Fig. 3) [rad/s^2]
      sliding_rate_scale: 30000.0  # ds/dt that maps to 1 on the normalized fuzzy input axis (Fig. 3) [rad/s^3]
      gain_min: 0.001  # k_fs for the output singleton ZO (Fig. 4: normalized 0) [V*s^2/rad]
      gain_max: 0.00117  # k_fs for the output singleton VB (Fig. 4: normalized 1) [V*s^2/rad]
      sliding_rate_time_constant: 0.002  # Low-pass time constant on the backward difference giving ds/dt [s]
