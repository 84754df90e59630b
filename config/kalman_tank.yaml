# Extended Kalman filter for the one tank of config/plant_tank.yaml (same model and noise);
# mode ukf runs the unscented filter (ukf.alpha, ukf.beta, ukf.kappa) on the same model.
kalman:
  ros__parameters:
    Ts: 1.0
    model:
      type: tank
      parameter_names: [area, k_pump, k_valve, height, offset]
      parameter_values: [1.0, 0.01, 0.02, 1.0, 0.0]
      substeps: 10
    noise:
      Q: [1.0e-7]
      R: [1.0e-5]
    mode: ekf                # or ukf
    ukf:
      alpha: 1.0e-3
      beta: 2.0
      kappa: 0.0
    x0: [0.1]
    P0: [1.0e-4]
