# The reference train (3 x E.402B, Sgmmns wagons, 3200 t, the third locomotive at the rear
# under radio control) on a level, straight 5 km route at a 60 km/h line speed: the
# eco-driving benchmark's plain case (benchmarks/bench_eco.py), where the energy-optimal
# run is maximum effort, coast and brake.
# `symtrain drive examples/route_level.yaml --distance "5 km" --arrival "600 s"`
name: route_level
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
  speed_limits:
    - {from: -2 km, value: 60 km/h}
adhesion: dry
manoeuvre:
  kind: start
  acceleration: 0.1 m/s2
simulation:
  scheme: rk4
  step: 5 ms
  duration: 600 s
  output_step: 0.5 s
