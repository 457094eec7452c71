# A complete symtrain input file, annotated.  Every quantity carries its unit; the file is
# checked before anything is compiled (symtrain check examples/annotated.yaml).
name: annotated-example            # used for the result folder (default: file name)

catalogue: []                      # extra catalogue folders (vehicles/*.yaml, couplers.yaml),
                                   # relative to this file; they may shadow bundled entries

vehicle_types:                     # new types derived from catalogue types
  Sgmmns_heavy:
    base: Sgmmns
    params:
      tare: 17 t                   # any catalogue parameter, with its unit
      brake_block_type: composite

coupler_types:                     # coupler sets derived from catalogue sets
  tight_screw:
    base: uic_screw
    params:
      pretension: 30 kN            # screw tightened: buffers pressed at rest
      slack: 0 mm

train:
  # the consist, head first.  Locomotives take a role: lead (driver's cab), multiple
  # (wired multiple unit, no delay) or remote (radio, with radio_delay).  Wagons take a
  # payload as a fraction of their capacity.  count repeats an entry.
  consist:
    - {type: E402B, role: lead}
    - {type: E402B, role: multiple}
    - {type: Sgmmns, payload: 100 %, count: 10}
    - {type: Sgmmns_heavy, payload: 40 %, count: 5, brake_mode: P}
    - {type: Sgmmns, payload: 0 %, count: 10}
    - {type: E402B, role: remote, radio_delay: 1 s}
  # instead of consist, 'generate' draws one by the paper's rule, e.g.
  # generate: {seed: 1, max_mass: 3200 t, max_length: 1500 m, head_locomotives: 2,
  #            rear_locomotives: 1, payload_min: 0 %, payload_max: 100 %}
  coupler: uic_screw               # default for every interface: uic_screw | uic_static | uic_static_buffers | uic_elastomer_hook | dac | linear | yours
  couplers: {2: tight_screw, 3: dac}   # per-interface overrides (0 = between vehicles 0 and 1)
  brake_mode: G                    # default distributor setting, G or P

track:
  head_position: 0 m               # where the head stands at t = 0; the train runs towards +s
  gradient:                        # piecewise constant, + uphill, averaged over each vehicle
    - {from: -2 km, value: 0 ‰}
    - {from: 300 m, value: 5 ‰}
    - {from: 900 m, value: -2 ‰}
  curves:
    - {from: 400 m, to: 700 m, radius: 500 m}
  curve_law: rockl                 # rockl (650/(R-55), 500/(R-30) below 300 m) or fs800 (800/R)
  speed_limits:                    # line speed at the lead locomotive, followed by the PID driver
    - {from: -2 km, value: 100 km/h}
    - {from: 1200 m, value: 60 km/h}

adhesion: dry                      # Polach parameter set: dry | wet

manoeuvre:
  # kind: start            -> PID driver follows v = initial_speed + acceleration * t
  # kind: emergency_brake  -> traction off, emergency application at t = 0 (default 30 km/h)
  # kind: service_brake    -> full-service application at t = 0
  # kind: custom           -> profile and brake events below
  kind: custom
  initial_speed: 20 km/h
  profile:                         # piecewise linear in time; all 'speed' (PID) or all 'command'
    - {t: 0 s, command: 0.3}       # command: +1 full traction ... -1 full electric brake
    - {t: 30 s, command: 0.3}
    - {t: 31 s, command: 0}
  brake:                           # brake-pipe events at the lead (and remotes after their delay)
    - {t: 40 s, application: full_service}   # or reduction: 0.8 bar
    - {t: 70 s, application: release}
  driver: {kp: 0.3 1/s, ki: 0.02 1/s2, kd: 0.5, tf: 2 s}   # PID gains (per acceleration, scaled by the train); D on the filtered measured speed

brake:
  model: coupled                   # empirical (fast) | offline (pipe solved first) | coupled (in the kernel)
  electro_pneumatic: false         # true: distributors follow the DAC data-line command
  cells_per_vehicle: 1             # pipe grid

simulation:
  scheme: rk4                      # euler | heun | midpoint | rk3 | rk4 | semi_implicit_euler
  step: 5 ms                       # fixed step (runtime data: changing it does not recompile)
  duration: 100 s
  output_step: 0.1 s               # recording stride; extremes are tracked at every step
  smoothing: false                 # smooth variants of max/min/steps (for gradients)
  backend: compiled                # compiled (generated C) | vm (CasADi VM, slow fallback)
  stop_when_stopped: false         # end early once every vehicle is below 0.01 m/s
  outputs: [p_bc, F_B, u]          # recorded quantities to keep besides x, v, F, v_ref (default: all)
  pressure_plot_times: [2 s, 10 s, 40 s, 75 s]   # times of the pressure-along-the-train plot
