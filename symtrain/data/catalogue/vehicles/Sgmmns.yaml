# Sgmmns 40' container flat wagon, 4 axles, 2 x Y25 bogies.
name: Sgmmns
kind: wagon
params:
  tare:                 {value: 15.5 t,    source: "[V] uniwagon.com Sgmmns 40' product page"}
  capacity:             {value: 74.5 t,    source: "[V] uniwagon.com (gross 90 t, 22.5 t/axle)"}
  length:               {value: 13.6 m,    source: "[V] uniwagon.com, length over buffers"}
  axles:                {value: 4,         source: "[V] 2 x Y25"}
  wheel_diameter:       {value: 920 mm,    source: "[D] physics.md 5.2"}
  rotating_mass_factor_loaded: {value: 0.04, source: "[D] physics.md 1 (loaded Sgmmns)"}
  rotating_mass_factor_empty:  {value: 0.09, source: "[D] physics.md 1 (empty Sgmmns)"}
  davis_a:              {value: 1.2 ‰,     source: "[D] physics.md 4.1"}
  davis_a_axle:         {value: 120 N,     source: "[D] physics.md 4.1 (per axle)"}
  davis_b:              {value: 3e-6 s/m,  source: "[D] physics.md 4.1 (0.003 N/(m/s) per kN)"}
  drag_area_loaded:     {value: 1.25 m2,   source: "[D] physics.md 4.1 (1.0-1.5 m2)"}
  drag_area_empty:      {value: 2.5 m2,    source: "[D] physics.md 4.1 (2-3 m2)"}
  start_resistance:     {value: 3 N/kN,    source: "[D] physics.md 4.4 (roller bearings)"}
  start_speed:          {value: 1.5 m/s,   source: "[D] physics.md 4.4"}
  brake_cylinder_area:  {value: 0.1295 m2, source: "[D] physics.md 5.2 (one 16in cylinder)"}
  brake_return_spring:  {value: 1.5 kN,    source: "[D] physics.md 6.4"}
  brake_rigging_ratio:  {value: 8,         source: "[D] physics.md 5.2"}
  brake_rigging_efficiency: {value: 0.84,  source: "[D] physics.md 5.2 (0.83-0.85)"}
  brake_blocks:         {value: 16,        source: "[D] physics.md 5.2 (Y25, one block per wheel side)"}
  brake_block_type:     {value: cast_iron, source: "[D] physics.md 5.2"}
  bc_max_loaded:        {value: 3.8 bar,   source: "[L] UIC 540 / EN 15355"}
  bc_max_empty:         {value: 1.6 bar,   source: "[D] physics.md 6.2 step 3 (1.5-1.8 bar empty)"}
  empty_loaded_threshold: {value: 35 t,    source: "[D] physics.md 5.2 (changeover at 30-40 t gross)"}
  load_device:          {value: changeover, source: "[D] physics.md 5.2 (empty/loaded changeover; proportional also offered)"}
