# Empirical UIC brake (physics.md 6.2).
signal_speed_emergency: {value: 250 m/s, source: "[L] UIC 540 minimum"}
signal_speed_service:   {value: 200 m/s, source: "[D] physics.md 6.2 (150-250 m/s)"}
bp_tau0_emergency:      {value: 0.5 s,   source: "[D] physics.md 6.2"}
bp_tau0_service:        {value: 2 s,     source: "[D] physics.md 6.2"}
bp_tau_per_m_emergency: {value: 5e-4 s/m, source: "[D] physics.md 6.2"}
bp_tau_per_m_service:   {value: 2e-3 s/m, source: "[D] physics.md 6.2"}
distributor_gain:       {value: 2.533,   source: "[D] 3.8 bar / 1.5 bar"}
fill_time_G:            {value: 24 s,    source: "[V] UIC 543 band 18-30 s (t95, middle)"}
fill_time_P:            {value: 4 s,     source: "[V] UIC 543 band 3-5 s"}
release_time_G:         {value: 52 s,    source: "[V] UIC 543 band 45-60 s (to 0.4 bar)"}
release_time_P:         {value: 17.5 s,  source: "[V] UIC 543 band 15-20 s"}
emergency_reduction:    {value: 5 bar,   source: "[L] BP vented to 0"}
full_service_reduction: {value: 1.5 bar, source: "[V] UIC 543, 5.0 -> 3.5 bar"}
