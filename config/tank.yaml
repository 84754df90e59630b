# The water tank of the course material, one shared params file for plant, kalman and
# observer (ros2 run ... --ros-args --params-file tank.yaml, or the launch file):
#   dh/dt = -10 d + 0.02 u,   dd/dt = 0   (d drifts only through process noise),
# measured y = h. A, B, C are continuous-time and ZOH-discretized at Ts.
# The /** section applies to every node; keys a node does not use (the observer has no
# noise.Q/noise.R) are ignored with one info line. Each node's own section may only hold
# that node's parameters (a typo there stops the node with one line).
/**:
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
plant:
  ros__parameters:
    x0: [1.0, 0.0]
    seed: 1
    excitation:
      type: updown          # -5, +5, -5, ... each for 10 s
      level: -5.0
      amplitude: 10.0
      period: 10.0
kalman:
  ros__parameters:
    mode: time_varying       # or steady_state
    x0: [0.0, 0.0]           # x(0|-1): the filter does not know the true start
    P0: [1.0, 0.0, 0.0, 1.0e-4]
observer:
  ros__parameters:
    design: butterworth      # order 2, Tr = 2 s: s^2 + 1.41 s + 1, mapped to z = exp(s Ts)
    Tr: 2.0
    x0: [0.0, 0.0]
