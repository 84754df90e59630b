# Kalman filter for the FOPDT plant of config/plant_fopdt.yaml (31 states: x and 30 delay states).
kalman:
  ros__parameters:
    Ts: 0.1
    model:
      type: fopdt
      T: 5.0
      K: 2.0
      tau: 3.0
      input_names: ["u"]
      output_names: ["y"]
    noise:
      Q: [1.0e-4]
      R: [0.16]
    mode: time_varying
