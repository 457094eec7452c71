# UIC pneumatic brake: brake pipe, driver's brake valve, distributor, reservoirs.
# Tags as elsewhere: [V] verified, [L] literature not re-read, [D] engineering default.
pipe_diameter:          {value: 32 mm,     source: "[V] EN 15355 scope: BP inner diameter 25-32 mm"}
pipe_friction:          {value: 0.025,     source: "[D] Darcy factor, smooth steel pipe, turbulent"}
hose_loss:              {value: 1.5,       source: "[D] local loss coefficient of a hose coupling with its cocks"}
temperature:            {value: 293 K,     source: "[D] isothermal flow at 20 C"}
bp_nominal:             {value: 5 bar,     source: "[V] UIC 541-1, railwaynews"}
main_reservoir:         {value: 9 bar,     source: "[L] 8-10 bar main reservoir"}
relay_valve_area:       {value: 2.5 cm2,   source: "[D] effective area of the relay valve of the driver's brake valve"}
relay_band:             {value: 0.2 bar,   source: "[D] proportional band of the relay valve"}
emergency_valve_area:   {value: 5 cm2,     source: "[D] emergency venting at the driver's brake valve"}
er_rate_application:    {value: 0.35 bar/s, source: "[D] service reduction of the equalising reservoir (1.5 bar in ~4 s)"}
er_rate_release:        {value: 1 bar/s,   source: "[D] equalising reservoir recharge"}
aux_reservoir_volume:   {value: 150 l,     source: "[D] UIC freight auxiliary reservoir for a 16in cylinder"}
cylinder_volume:        {value: 15 l,      source: "[D] 16in cylinder at working stroke incl. dead volume"}
fill_area_G:            {value: 1.22 mm2,   source: "[D] calibrated: G application t95 inside 18-30 s (tested)"}
fill_area_P:            {value: 7.5 mm2,     source: "[D] calibrated: P application inside 3-5 s (tested)"}
release_area_G:         {value: 1.33 mm2,   source: "[D] calibrated: G release to 0.4 bar inside 45-60 s (tested)"}
release_area_P:         {value: 4.5 mm2,   source: "[D] calibrated: P release inside 15-20 s (tested)"}
first_stage_area:       {value: 12 mm2,    source: "[D] quick first stage of the cylinder"}
first_stage_pressure:   {value: 0.5 bar,   source: "[D] physics.md 6.2 (0.4-0.7 bar)"}
quick_service_area:     {value: 2 mm2,     source: "[D] local brake-pipe venting of the quick-service stage"}
aux_charge_area:        {value: 3 mm2,     source: "[D] auxiliary-reservoir charging choke"}
sensitivity_threshold:  {value: 0.1 bar,   source: "[D] control-reservoir minus pipe pressure that starts an application"}
control_reservoir_tau:  {value: 10 s,      source: "[D] CR equalising choke: 0.3 bar/60 s absorbed, 0.6 bar/6 s applies (tested)"}
distributor_gain:       {value: 2.533,     source: "[D] 3.8 bar / 1.5 bar"}
ep_delay:               {value: 0.1 s,     source: "[D] electro-pneumatic command delay over the DAC data line"}
accelerator_area:       {value: 1 cm2,     source: "[D] emergency accelerator vent per distributor; calibrated: 250-300 m/s propagation (tested)"}
accelerator_threshold:  {value: 0.3 bar,   source: "[D] trips at about 1.5 bar/s of pipe drop (tau 0.2 s); full service drops at 0.35 bar/s; above ~0.4 bar the relay fails and the front slows to ~150 m/s"}
accelerator_tau:        {value: 0.2 s,     source: "[D] accelerator chamber choke"}
