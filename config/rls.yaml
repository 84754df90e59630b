# Recursive least squares of a first-order ARX model with 3 samples of delay (tau = 0.3 s
# at Ts = 0.1 s) and forgetting 0.99 (memory about 100 samples = 10 s). Publishes
# /rls/parameters: a1, b1, T, K, dc_gain and their _std. With adapt.target: kalman it retunes
# the kalman node's model.T and model.K when std(T)/T and std(K)/K < 5 %, at most every 5 s,
# and only when T or K moved by more than 2 %.
rls:
  ros__parameters:
    Ts: 0.1
    input_name: "u"
    output_name: "y"
    method: rls
    order:
      na: 1
      nb: 1
    delay: 3
    forgetting: 0.99
    adapt:
      target: ""
      max_rel_std: 0.05
      min_interval: 5.0
      min_change: 0.02
      min_updates: 100
