# FS/Trenitalia E.402B, Bo'Bo' electric locomotive.
# Each value: {value: quantity with unit, source: where it comes from}.
# Tags: [V] verified in a public source, [L] from literature not re-read, [D] engineering
# default (see shared/reference/physics.md of the symtrain design notes).
name: E402B
kind: locomotive
params:
  mass:                 {value: 89 t,      source: "[V] it.wikipedia E.402; physics.md 5.1"}
  length:               {value: 19.42 m,   source: "[V] it.wikipedia (over buffers assumed)"}
  axles:                {value: 4,         source: "[V] Bo'Bo'"}
  wheel_diameter:       {value: 1250 mm,   source: "[V] it.wikipedia (new wheels)"}
  gear_ratio:           {value: 3.957,     source: "[V] 23/91 transmission, i_g = 91/23"}
  wheelset_inertia:     {value: 150 kg.m2, source: "[D] physics.md 3.5"}
  rotor_inertia:        {value: 50 kg.m2,  source: "[D] physics.md 3.5 (40-70 kg m2)"}
  rotating_mass_factor: {value: 0.03,      source: "[D] body only; axles and motors are explicit states (total ~0.15 with them)"}
  max_tractive_effort:  {value: 280 kN,    source: "[V] cryer.org.uk (Wikipedia mirror)"}
  traction_power:       {value: 6000 kW,   source: "[V] one-hour rating, it.wikipedia"}
  ed_brake_effort:      {value: 150 kN,    source: "[D] physics.md 5.1 (class of 6 MW 4-axle locos)"}
  ed_brake_power:       {value: 6000 kW,   source: "[D] physics.md 5.1"}
  ed_fade_low:          {value: 3 km/h,    source: "[D] physics.md 5.1"}
  ed_fade_high:         {value: 10 km/h,   source: "[D] physics.md 5.1"}
  davis_a:              {value: 1.5 ‰,     source: "[D] physics.md 4.1 (1.5 per mille of weight)"}
  davis_a_axle:         {value: 0 N,       source: "[D] included in davis_a"}
  davis_b:              {value: 3e-6 s/m,  source: "[D] physics.md 4.1 (0.003 N/(m/s) per kN)"}
  drag_area_loaded:     {value: 8 m2,      source: "[D] physics.md 4.1 (leading vehicle C_d A_f)"}
  drag_area_empty:      {value: 8 m2,      source: "[D] same as loaded"}
  capacity:             {value: 0 t,       source: "locomotive: no payload"}
  start_resistance:     {value: 3 N/kN,    source: "[D] physics.md 4.4 (roller bearings)"}
  start_speed:          {value: 1.5 m/s,   source: "[D] physics.md 4.4"}
  brake_cylinder_area:  {value: 0.1295 m2, source: "[D] one 16in cylinder equivalent; loco brake data not found"}
  brake_return_spring:  {value: 1.5 kN,    source: "[D] physics.md 6.4"}
  brake_rigging_ratio:  {value: 8.5,       source: "[D] chosen so the loco braked weight is ~70 % of its mass"}
  brake_rigging_efficiency: {value: 0.85,  source: "[D] physics.md 6.4"}
  brake_blocks:         {value: 16,        source: "[D]"}
  brake_block_type:     {value: composite, source: "[D] modern locomotive"}
  bc_max_loaded:        {value: 3.8 bar,   source: "[L] UIC 540 / EN 15355"}
  bc_max_empty:         {value: 3.8 bar,   source: "[D] no load device on the loco"}
  empty_loaded_threshold: {value: 0 t,     source: "no load device"}
  load_device:          {value: none, source: "no load device on the locomotive"}
