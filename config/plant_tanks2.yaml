# Two tanks in cascade (nonlinear): the upper tank's valve feeds the lower one,
#   dh1/dt = (k_pump u - k_valve1 sqrt(h1)) / area1,
#   dh2/dt = (k_valve1 sqrt(h1) - k_valve2 sqrt(h2)) / area2,   y = h2 + offset + v,
# both levels held in [0, height] (overflow lost). The pump switches between the steady
# inputs of 10 % and 90 % of the height in the lower tank.
plant:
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
    x0: [0.064, 0.1]
    seed: 1
    excitation:
      type: updown
      level: 0.6324555320336759
      amplitude: 1.2649110640673518
      period: 600.0
    real_time_factor: 1.0
    samples: 0
    wait_for_subscribers: 0
