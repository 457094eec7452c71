# Wheel-rail contact and Polach creep parameters.
contact:
  youngs_modulus:    {value: 210 GPa, source: "[L] steel"}
  poisson_ratio:     {value: 0.3,     source: "[L] steel"}
  shear_modulus:     {value: 80 GPa,  source: "[L] physics.md 3.3 (80-81 GPa)"}
  rail_crown_radius: {value: 300 mm,  source: "[D] physics.md 3.1"}
  creep_speed_floor: {value: 0.3 m/s, source: "[D] physics.md 3.3 (V_min 0.1-0.5 m/s)"}
dry:
  kA:  {value: 1.0,  source: "[L] Polach 2005, dry"}
  kS:  {value: 0.4,  source: "[L] Polach 2005, dry"}
  mu0: {value: 0.55, source: "[L] Polach 2005, dry"}
  A:   {value: 0.4,  source: "[L] Polach 2005, dry"}
  B:   {value: 0.6 s/m, source: "[L] Polach 2005, dry"}
wet:
  kA:  {value: 0.3,   source: "[L] Polach 2005, wet"}
  kS:  {value: 0.075, source: "[L] Polach 2005, wet"}
  mu0: {value: 0.3,   source: "[L] Polach 2005, wet"}
  A:   {value: 0.4,   source: "[L] Polach 2005, wet"}
  B:   {value: 0.2 s/m, source: "[L] Polach 2005, wet"}
# ideal: a verification knob, a traction source without wheel-rail creep: no adhesion limit
# (mu0 = 100) and a contact 1000 times stiffer in creep than dry rail, so the creep force
# follows the demand within milliseconds at a slip of ~1e-6 m/s (the wheelsets' rotation
# still adds its inertia)
ideal:
  kA:  {value: 1000,  source: "[D] verification: creep slope x 1000"}
  kS:  {value: 1000,  source: "[D] verification: creep slope x 1000"}
  mu0: {value: 100,   source: "[D] verification: no adhesion limit"}
  A:   {value: 1.0,   source: "[D] verification: no falling friction"}
  B:   {value: 0 s/m, source: "[D] verification: no falling friction"}
