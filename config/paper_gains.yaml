# The controller gains of the paper's Section IV, in SI units, with Table 3's parameter ranges.
#
#   run_experiment --params-file config/paper_gains.yaml --controller afsmc
#
# On a plant built from Table 2 these gains go unstable: Table 3 starts phi_3 at 9.6e-3 and
# bounds it below by 9.6e-4, while Table 2 implies phi_3 = 4.8e-4.  The term phi_hat_3 x3 of (14)
# then feeds back more acceleration than the plant's own phi_3 x3 absorbs: with exact phi_1, phi_2
# the characteristic polynomial's x3 coefficient phi_3 - phi_hat_3 + phi_1 c2 + k_s is negative.
# The paper gives one k_s (3e-5) and a normalized fuzzy output in [0, 1]: k_fs = 3e-5 * output.
# It gives no boundary layer sigma: the tuned default is kept.  The adaptation is (19) as printed:
# no integral term, dead zone, adaptation low-pass or e-modification (docs/robustness.md).
/**/controller:
  ros__parameters:
    afsmc:
      integral_gain: 0.0
      adaptation_dead_zone: 0.0
      adaptation_filter_hz: 0.0
      e_modification: 0.0
      c1: 38000.0
      c2: 600.0
      gain_min: 0.0
      gain_max: 3.0e-5
      switching_gain: 0.01
      gamma_1: 1.0e-17
      gamma_2: 3.0e-8
      gamma_3: 1.0e-8
      phi_1_initial: 1.1e-6
      phi_1_min: 1.1e-7
      phi_1_max: 1.1e-5
      phi_2_initial: 0.37
      phi_2_min: 0.037
      phi_2_max: 3.7
      phi_3_initial: 9.6e-3
      phi_3_min: 9.6e-4
      phi_3_max: 9.6e-2
    asmc:
      integral_gain: 0.0
      adaptation_dead_zone: 0.0
      adaptation_filter_hz: 0.0
      e_modification: 0.0
      c1: 38000.0
      c2: 600.0
      proportional_gain: 3.0e-5
      switching_gain: 0.01
      gamma_1: 1.0e-17
      gamma_2: 3.0e-8
      gamma_3: 1.0e-8
      phi_1_initial: 1.1e-6
      phi_1_min: 1.1e-7
      phi_1_max: 1.1e-5
      phi_2_initial: 0.37
      phi_2_min: 0.037
      phi_2_max: 3.7
      phi_3_initial: 9.6e-3
      phi_3_min: 9.6e-4
      phi_3_max: 9.6e-2
    smc:
      # "the same as the AFSMC except that the system parameter variations and self-adjustable
      # proportional gain are not considered" (Sec. IV-B): Table 3's initial values, fixed.
      c1: 38000.0
      c2: 600.0
      proportional_gain: 3.0e-5
      switching_gain: 0.01
      phi_1_initial: 1.1e-6
      phi_2_initial: 0.37
      phi_3_initial: 9.6e-3
    pid:
      # k_p = 1.8, k_i = 0.16, k_d = 0.09 read as SI (V/rad, V/(rad s), V s/rad).
      kp: 1.8
      ki: 0.16
      kd: 0.09
