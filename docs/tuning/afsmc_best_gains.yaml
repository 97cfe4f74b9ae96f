# Best gains of the circhyd tune study 'afsmc_tune': trial 17 of 50,
# objective 0.205681 deg (worst case gait_1.0s_10kg; the starting gains, trial 0: 0.408065 deg)
# over paper_sine_0kg, paper_sine_20kg, gait_1.0s_10kg. Made by: circhyd tune --law afsmc --trials 50 --duration 20 --output /tmp/e_study20/tune_afsmc
# The last seven lines are the defaults of when the study ran (not searched then), so that
# the file gives the same run whatever today's defaults are.
# Load with: circhyd run --params-file /tmp/e_study20/tune_afsmc/best_gains.yaml
/**/controller:
  ros__parameters:
    law: afsmc
    afsmc:
      c1: 35106.82234733911
      c2: 138.66754077555896
      gain_min: 0.0008513452591367734
      gain_max: 0.0009138138279634878
      gamma_2: 0.00028755807978731845
      boundary_layer: 41.75100582701906
      gamma_1: 1.0e-11
      gamma_3: 2.3e-11
      integral_gain: 200000.0
      adaptation_filter_hz: 50.0
      e_modification: 0.001
      adaptation_dead_zone: 100.0
      phi_2_initial: 0.34
