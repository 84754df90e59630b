# Kalman filter of the adaptive loop: the FOPDT model of config/plant_adaptive.yaml; the rls
# node of config/rls.yaml (adapt.target: kalman) retunes model.T and model.K at run time.
kalman:
  ros__parameters:
    Ts: 0.1
    model:
      type: fopdt
      T: 5.0
      K: 2.0
      tau: 0.3
      input_names: ["u"]
      output_names: ["y"]
    noise:
      Q: [1.0e-5]
      R: [1.0e-4]
    mode: time_varying
