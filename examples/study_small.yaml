# A 50-train validation study (the paper's population rule), two manoeuvres, two coupler
# models; compares the detailed buffer model with the paper's comparison model (buffers
# without rate dependence, same draw gear: TSDYN-like) (paper Figs. 7, 8).  Brakes by the
# paper's route: the pneumatic brake solved off-line, its pressures fed to the train.
name: small-validation
population:
  size: 50
  seed: 1
  locomotive: E402B
  wagons: {Sgmmns: 1.0}
  max_mass: 3200 t
  max_length: 1500 m
  payload_min: 0 %
  payload_max: 100 %
  head_locomotives: 2
  rear_locomotives: 1
  radio_delay: 1 s
manoeuvres: [start, emergency_brake]
brake: {model: offline}
variants:
  detailed: {coupler: uic_screw}
  static_buffers: {coupler: uic_static_buffers}
compare: [static_buffers, detailed]
simulation:
  step: 5 ms
