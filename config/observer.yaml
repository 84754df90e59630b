# Luenberger observer for the water tank of config/plant.yaml: Butterworth poles of order 2
# with response time Tr = 2 s (s^2 + 1.41 s + 1), mapped to z = exp(s Ts).
observer:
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
    design: butterworth
    Tr: 2.0
    x0: [0.0, 0.0]
