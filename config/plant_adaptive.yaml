# FOPDT plant for the adaptive loop: dx/dt = -x/T + K u(t - tau), T = 5 s, K = 2, tau = 0.3 s
# (3 delay states at Ts = 0.1 s), PRBS of 3 s bits. model.T and model.K change at run time
# (ros2 param set /plant model.T 10.0), the state carries on.
plant:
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
      Q: [1.0e-5]    # process noise on x
      R: [1.0e-4]    # measurement noise variance (std 0.01)
    seed: 11
    excitation:
      type: prbs
      level: 0.0
      amplitude: 1.0
      period: 3.0
      seed: 4
    real_time_factor: 1.0
    samples: 0
    wait_for_subscribers: 0
