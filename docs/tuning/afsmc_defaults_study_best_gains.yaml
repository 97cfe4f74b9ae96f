# Best gains of the circhyd tune study 'afsmc_tune': trial 236 of 300,
# objective 1.14899 x goal (worst case paper_sine_20kg_friction_servo_disturbance; the starting gains, trial 0: 36.0244 x goal)
# over paper_sine_0kg, paper_sine_10kg, paper_sine_20kg, gait_1.0s_0kg, gait_1.0s_10kg, gait_1.0s_x1.2_10kg, gait_1.6s_x1.2_10kg, gait_1.0s_10kg_worst_corner, gait_1.0s_10kg_supply_pressure_x0.7, paper_sine_20kg_friction_servo_disturbance, multisine_2.5hz_10kg. Made by: circhyd tune --law afsmc --trials 300 --engine fast --objective goals --scenarios paper_sine_0kg,paper_sine_10kg,paper_sine_20kg,gait_1.0s_0kg,gait_1.0s_10kg,gait_1.0s_x1.2_10kg,gait_1.6s_x1.2_10kg,gait_1.0s_10kg_worst_corner,gait_1.0s_10kg_supply_pressure_x0.7,paper_sine_20kg_friction_servo_disturbance,multisine_2.5hz_10kg --start docs/tuning/afsmc_best_gains.yaml --output build/tune_afsmc_goals2
# Load with: circhyd run --params-file build/tune_afsmc_goals2/best_gains.yaml
/**/controller:
  ros__parameters:
    law: afsmc
    afsmc:
      c1: 23857.01638817213
      c2: 86.66184492927206
      gain_min: 0.001001453125841792
      gain_max: 0.0011662710856943886
      gamma_2: 0.0006256843086442957
      boundary_layer: 10.8908195733223
      gamma_1: 2.1441612033981645e-11
      gamma_3: 2.980187932045209e-10
      integral_gain: 27964.075373405423
      adaptation_filter_hz: 17.135550754821125
      e_modification: 0.0003548492440760509
      adaptation_dead_zone: 35.77845057861173
      phi_2_initial: 0.3205926170874352
