# Water tank of the course material: level h and an unmeasured disturbance d,
#   dh/dt = -10 d + 0.02 u,   dd/dt = 0   (d drifts only through process noise),
# measured y = h. A, B, C are continuous-time and ZOH-discretized at Ts.
plant:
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
      Q: [1.0e-4, 0.0, 0.0, 1.0e-7]   # discrete process noise on (level, disturbance), G = I
      R: [0.01]                       # level sensor variance (std 0.1)
    x0: [1.0, 0.0]
    seed: 1
    excitation:
      type: updown          # -5, +5, -5, ... each for 10 s
      level: -5.0
      amplitude: 10.0
      period: 10.0
    real_time_factor: 1.0
    samples: 0
    wait_for_subscribers: 0
