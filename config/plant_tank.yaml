# One tank with a valve outflow (nonlinear): dh/dt = (k_pump u - k_valve sqrt(h)) / area,
# y = h + offset + v; the level is held in [0, height] (overflow is lost). Integrated over Ts
# by RK4 with model.substeps steps. The pump switches between the steady inputs of 10 % and
# 90 % of the height (0.632 and 1.897: k_pump u = k_valve sqrt(h)).
plant:
  ros__parameters:
    Ts: 1.0
    model:
      type: tank
      parameter_names: [area, k_pump, k_valve, height, offset]
      parameter_values: [1.0, 0.01, 0.02, 1.0, 0.0]
      substeps: 10
    noise:
      Q: [1.0e-7]           # process noise on the level per sample [m^2]
      R: [1.0e-5]           # level sensor variance (std 3 mm)
    x0: [0.1]
    seed: 1
    excitation:
      type: updown          # 10 % level input for 600 s, then the 90 % one, ...
      level: 0.6324555320336759
      amplitude: 1.2649110640673518
      period: 600.0
    real_time_factor: 1.0
    samples: 0
    wait_for_subscribers: 0
