# Identification mode: AFSMC with composite (prediction-error) adaptation, so that phi_hat
# identifies phi of (9) on a persistently exciting trajectory (a sum of sines, a gait):
#
#   circhyd run --params-file config/identification.yaml --controller afsmc
#
# composite_gain adds -gamma_i kappa (R phi_hat - Q)_i to (19) (docs/robustness.md,
# "Identification: composite adaptation"); gamma_3 is 100 times the default so that phi_hat_3
# converges as fast as phi_hat_1 (gamma_i kappa <W_f,i^2> about 1/s on the 2.5 Hz multi-sine);
# prediction_disturbance_gain adapts d_t = d_0 + d_1 sin(x1) inside the prediction (a payload's
# gravity would otherwise bias phi_hat_3).  On the model (9) each phi_hat comes within 20 % of
# the truth within 20 s; on the nonlinear plant (1)-(8) phi_hat goes where (9) fits that plant
# best, which is not Table 2's linearization, and the tracking is worse without payload: keep it
# for identification, not for control.  The file sets every gain the identification was
# measured with (the sliding surface, the fuzzy gain and the robust-adaptation terms), so that
# it does not depend on the tracking defaults, which come from a tune study (docs/tuning.md).
/**/controller:
  ros__parameters:
    afsmc:
      composite_gain: 2.0e7
      gamma_1: 1.0e-11
      gamma_2: 3.0e-5
      gamma_3: 2.3e-9
      prediction_disturbance_gain: 3.0e-6
      c1: 37000.0
      c2: 105.0
      boundary_layer: 34.0
      integral_gain: 200000.0
      gain_min: 0.00035
      gain_max: 0.00086
      adaptation_dead_zone: 100.0
      adaptation_filter_hz: 50.0
      e_modification: 0.001
