# Extended Kalman filter for the cascaded tanks of config/plant_tanks2.yaml; mode ukf for
# the unscented filter.
kalman:
  ros__parameters:
    Ts: 1.0
    model:
      type: tanks2
      parameter_names: [area1, area2, k_pump, k_valve1, k_valve2, height, offset]
      parameter_values: [1.0, 1.0, 0.01, 0.025, 0.02, 1.0, 0.0]
      substeps: 10
    noise:
      Q: [1.0e-7, 0.0, 0.0, 1.0e-7]
      R: [1.0e-5]
    mode: ekf
    ukf:
      alpha: 1.0e-3
      beta: 2.0
      kappa: 0.0
    x0: [0.064, 0.1]
    P0: [1.0e-4, 0.0, 0.0, 1.0e-4]
