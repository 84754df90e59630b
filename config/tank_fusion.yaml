# The water tank with three sensors fused into one estimate (issue 23):
#   dh/dt = -10 d + 0.02 u,   dd/dt = 0   (level h, outflow disturbance d),
# an ultrasonic level sensor at 20 Hz (noisy, std 0.1), a pressure (level) sensor at 2 Hz
# (precise, std 0.01, arriving 0.3 s late through a gateway) and an outflow meter 10 d at
# 6.7 Hz (std 0.05). The plant simulates at Ts = 0.05 s and publishes each sensor on its
# own topic (plant/ultrasonic, plant/pressure, plant/flow) as well as plant/measurement;
# kalman fuses the three:
#   ros2 run estimation_nodes plant --ros-args --params-file tank_fusion.yaml
#   ros2 run estimation_nodes kalman --ros-args --params-file tank_fusion.yaml
/**:
  ros__parameters:
    Ts: 0.05
    model:
      type: state_space
      continuous: true
      A: [0.0, -10.0, 0.0, 0.0]
      B: [0.02, 0.0]
      C: [1.0, 0.0, 1.0, 0.0, 0.0, 10.0]
      D: [0.0, 0.0, 0.0]
      state_names: [level, disturbance]
      input_names: [pump]
      output_names: [level_ultrasonic, level_pressure, outflow]
    noise:
      Q: [5.0e-5, 0.0, 0.0, 5.0e-8]   # discrete process noise per Ts on (level, disturbance)
      R: [0.01, 0.0, 0.0, 0.0, 1.0e-4, 0.0, 0.0, 0.0, 0.0025]
plant:
  ros__parameters:
    x0: [1.0, 0.0]
    seed: 1
    excitation:
      type: updown          # -5, +5, -5, ... each for 10 s
      level: -5.0
      amplitude: 10.0
      period: 10.0
    sensors: [ultrasonic, pressure, flow]
    sensors.ultrasonic.outputs: [level_ultrasonic]
    sensors.pressure.outputs: [level_pressure]
    sensors.pressure.every: 10          # 2 Hz
    sensors.pressure.delay: 0.3         # s, sent late, stamped with its sample
    sensors.flow.outputs: [outflow]
    sensors.flow.every: 3               # 6.7 Hz
kalman:
  ros__parameters:
    mode: time_varying
    x0: [0.0, 0.0]
    P0: [1.0, 0.0, 0.0, 1.0e-4]
    sensors: [ultrasonic, pressure, flow]
    history_length: 1.0                 # s: the pressure's 0.3 s delay is re-run exactly
    publish_rate: 50.0                  # Hz on ~/estimate_now, for a controller
    sensors.ultrasonic.topic: plant/ultrasonic
    sensors.ultrasonic.outputs: [level_ultrasonic]
    sensors.ultrasonic.timeout: 0.5
    sensors.pressure.topic: plant/pressure
    sensors.pressure.outputs: [level_pressure]
    sensors.pressure.timeout: 2.0
    sensors.flow.topic: plant/flow
    sensors.flow.outputs: [outflow]
    sensors.flow.timeout: 1.0
