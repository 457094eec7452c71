# The bundled reference train: the paper's validation population rule (3 x E.402B +
# Sgmmns container wagons, payloads drawn so that the train reaches 3200 t or 1500 m),
# two locomotives at the head and the third at the rear under radio control.
# Manoeuvre: start from standstill at 0.1 m/s^2 for 60 s on straight track.
name: reference
train:
  generate:
    seed: 2025
    locomotive: E402B
    wagon: Sgmmns
    max_mass: 3200 t
    max_length: 1500 m
    payload_min: 0 %
    payload_max: 100 %
    head_locomotives: 2
    rear_locomotives: 1
    radio_delay: 1 s
  coupler: uic_screw
  brake_mode: G
track:
  gradient:
    - {from: 0 m, value: 0 ‰}
adhesion: dry
manoeuvre:
  kind: start
  acceleration: 0.1 m/s2
simulation:
  scheme: rk4
  step: 5 ms
  duration: 60 s
  output_step: 0.1 s
