# A 50-train validation study (the paper's population rule), two manoeuvres, two coupler
# models; compares the detailed buffer model with the simple coupler (paper Figs. 7, 8).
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
variants:
  detailed: {coupler: uic_screw}
  simple: {coupler: simple}
compare: [detailed, simple]
simulation:
  step: 5 ms
