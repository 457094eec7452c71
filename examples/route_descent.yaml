# The reference train (3 x E.402B, Sgmmns wagons, 3200 t, the third locomotive at the rear
# under radio control) on a 5 km descent: level to 1 km, then 10 per mille down to the stop
# at 5 km, a 40 km/h restriction between 3.0 and 3.5 km.  The locomotives' ED brakes do not
# hold a train at rest (they fade below 3 km/h), and braking the descent with them pushes
# the wagons against the head: the stop needs the air brake.
#   symtrain drive examples/route_descent.yaml --distance "5 km" --arrival "600 s" \
#       --air-brake --groups distributed --compression-max "250 kN"
name: route_descent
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
  head_position: 0 m
  gradient:
    - {from: -2 km, value: 0 ‰}
    - {from: 1 km, value: -10 ‰}
  speed_limits:
    - {from: -2 km, value: 60 km/h}
    - {from: 3000 m, value: 40 km/h}
    - {from: 3500 m, value: 60 km/h}
adhesion: dry
manoeuvre:
  kind: start
  acceleration: 0.1 m/s2
simulation:
  scheme: rk4
  step: 5 ms
  duration: 600 s
  output_step: 0.5 s
