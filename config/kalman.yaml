# Kalman filter for the water tank of config/plant.yaml (same model and noise).
kalman:
  ros__parameters:
    Ts: 0.1
    model:
      type: state_space
      continuous: true
      A: [0.0, -10.0, 0.0, 0.0]
      B: [0.02, 0.0]
      C: [1.0, 0.0]
      D: [0.0]
      state_names: [level, disturbance]
      input_names: [pump]
      output_names: [level]
    noise:
      Q: [1.0e-4, 0.0, 0.0, 1.0e-7]
      R: [0.01]
    mode: time_varying       # or steady_state
    x0: [0.0, 0.0]           # x(0|-1): the filter does not know the true start
    P0: [1.0, 0.0, 0.0, 1.0e-4]
