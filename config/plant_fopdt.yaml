# First-order plus dead time plant dx/dt = -x/T + K u(t - tau), T = 5 s, K = 2 (DC gain 10),
# tau = 3 s: 30 delay states at Ts = 0.1 s. PRBS input, measurement noise for about 20 dB SNR
# (output variance 16.2 under this PRBS against R = 0.16).
plant:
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
      Q: [1.0e-4]    # process noise on x
      R: [0.16]      # measurement noise variance (std 0.4): SNR about 20 dB under the PRBS
    seed: 7
    excitation:
      type: prbs
      level: 0.0
      amplitude: 1.0
      period: 2.0    # bit hold time [s]
      seed: 3
    real_time_factor: 1.0
    samples: 0
    wait_for_subscribers: 0
