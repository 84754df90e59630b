# Luenberger observer for the FOPDT plant: one pole for x (Butterworth order 1, Tr = 2 s);
# the 30 delay states hold known past inputs and are not corrected (poles at z = 0).
observer:
  ros__parameters:
    Ts: 0.1
    model:
      type: fopdt
      T: 5.0
      K: 2.0
      tau: 3.0
      input_names: ["u"]
      output_names: ["y"]
    design: butterworth
    Tr: 2.0
