# Coupler sets.  kind selects the component class; params are its physical parameters.
uic_screw:
  kind: uic_screw
  description: UIC side buffers (Cheli-Melzi structure) + draw gear + screw coupling
  params:
    buffer_preload:        {value: 20 kN,      source: "[D] physics.md 2.1"}
    buffer_preload_onset:  {value: 0.5 mm,     source: "[D] seat compliance; keeps the force continuous at contact"}
    buffer_stiffness:      {value: 2.3 MN/m,   source: "[D] physics.md 2.1 (262 kN at 105 mm)"}
    buffer_k1:             {value: 5 MN/m,     source: "[D] physics.md 2.1 (tau1 = 0.02 s)"}
    buffer_c1:             {value: 100 kN.s/m, source: "[D] physics.md 2.1"}
    buffer_k2:             {value: 2 MN/m,     source: "[D] physics.md 2.1 (tau2 = 0.5 s)"}
    buffer_c2:             {value: 1000 kN.s/m, source: "[D] physics.md 2.1"}
    buffer_friction:       {value: 0.2,        source: "[D] physics.md 2.1 (0.15-0.3)"}
    buffer_misalignment:   {value: 0 deg,      source: "[D] straight track"}
    buffer_friction_speed: {value: 0.002 m/s,  source: "[D] physics.md 2.1"}
    buffer_stroke:         {value: 105 mm,     source: "[V] EN 15551 freight buffers"}
    buffer_end_stiffness:  {value: 100 MN/m,   source: "[D] physics.md 2.1 (1e8-1e9, low end for the fixed step)"}
    drawgear_preload:      {value: 20 kN,      source: "[D] physics.md 2.2"}
    drawgear_stiffness:    {value: 4 MN/m,     source: "[D] physics.md 2.2"}
    drawgear_travel:       {value: 60 mm,      source: "[D] physics.md 2.2"}
    drawgear_end_stiffness: {value: 50 MN/m,   source: "[D] physics.md 2.2"}
    screw_stiffness:       {value: 40 MN/m,    source: "[D] physics.md 2.2 (30-60 MN/m)"}
    drawgear_hysteresis:   {value: 0.2,        source: "[D] physics.md 2.2 (0.2-0.3)"}
    drawgear_lock_stiffness: {value: 300 MN/m, source: "[D] stick stiffness of the draw gear's friction element (wedges locked): the friction force reverses over 2 beta F / k (0.2 mm at 150 kN); exact variant only"}
    drawgear_damping:      {value: 20 kN.s/m,  source: "[D] small viscous term"}
    pretension:            {value: 0 kN,       source: "[D] loosely coupled freight train"}
    slack:                 {value: 10 mm,      source: "[D] physics.md 2.2 (5-20 mm)"}
    breaking_load:         {value: 850 kN,     source: "[L] EN 15566 / UIC 520 screw coupling"}
uic_elastomer_hook:
  kind: uic_elastomer_hook
  description: "the paper's hook model: UIC buffers as uic_screw, draw path an elastomer - nonlinear (progressive) spring in parallel with a nonlinear (degressive) damper; the law describes gear, hook and screw together"
  params:
    buffer_preload:        {value: 20 kN,      source: "[D] physics.md 2.1"}
    buffer_preload_onset:  {value: 0.5 mm,     source: "[D] seat compliance; keeps the force continuous at contact"}
    buffer_stiffness:      {value: 2.3 MN/m,   source: "[D] physics.md 2.1 (262 kN at 105 mm)"}
    buffer_k1:             {value: 5 MN/m,     source: "[D] physics.md 2.1 (tau1 = 0.02 s)"}
    buffer_c1:             {value: 100 kN.s/m, source: "[D] physics.md 2.1"}
    buffer_k2:             {value: 2 MN/m,     source: "[D] physics.md 2.1 (tau2 = 0.5 s)"}
    buffer_c2:             {value: 1000 kN.s/m, source: "[D] physics.md 2.1"}
    buffer_friction:       {value: 0.2,        source: "[D] physics.md 2.1 (0.15-0.3)"}
    buffer_misalignment:   {value: 0 deg,      source: "[D] straight track"}
    buffer_friction_speed: {value: 0.002 m/s,  source: "[D] physics.md 2.1"}
    buffer_stroke:         {value: 105 mm,     source: "[V] EN 15551 freight buffers"}
    buffer_end_stiffness:  {value: 100 MN/m,   source: "[D] physics.md 2.1 (1e8-1e9, low end for the fixed step)"}
    hook_preload:          {value: 20 kN,      source: "[D] as uic_screw drawgear_preload (physics.md 2.2)"}
    hook_preload_onset:    {value: 0.5 mm,     source: "[D] as the buffers' onset: keeps the force continuous at engagement"}
    hook_stiffness:        {value: 3.6 MN/m,   source: "[D] physics.md 2.2 draw gear 4 MN/m in series with the 40 MN/m screw"}
    hook_knee:             {value: 80 mm,      source: "[D] tangent stiffness rising from 3.6 to 8.7 MN/m over the 60 mm travel (elastomers ~5 -> 20 MN/m, physics.md 2.4)"}
    hook_damper:           {value: 200 kN.s/m, source: "[D] assumption: 20 kN at 0.1 m/s, the order of the draw-gear friction force at mid travel"}
    hook_damper_speed:     {value: 0.1 m/s,    source: "[D] reference speed of the damper law"}
    hook_damper_exponent:  {value: 0.3,        source: "[D] assumption: degressive elastomer/hydraulic damping, force ~ |v|^0.3"}
    hook_damper_regularisation: {value: 0.001 m/s, source: "[D] linear below 1 mm/s (a finite slope at rest)"}
    hook_travel:           {value: 60 mm,      source: "[D] physics.md 2.2"}
    hook_end_stiffness:    {value: 50 MN/m,    source: "[D] physics.md 2.2"}
    pretension:            {value: 0 kN,       source: "[D] loosely coupled freight train"}
    slack:                 {value: 10 mm,      source: "[D] physics.md 2.2 (5-20 mm)"}
    breaking_load:         {value: 850 kN,     source: "[L] EN 15566 / UIC 520 screw coupling"}
uic_static:
  kind: uic_static
  description: UIC coupling with static characteristics only - drops the buffers' Maxwell elements and friction and the draw-gear hysteresis (a small viscous term remains)
  params:
    buffer_preload:        {value: 20 kN,      source: "[D] as uic_screw"}
    buffer_preload_onset:  {value: 0.5 mm,     source: "[D] as uic_screw"}
    buffer_stiffness:      {value: 2.3 MN/m,   source: "[D] as uic_screw"}
    buffer_stroke:         {value: 105 mm,     source: "[V] EN 15551"}
    buffer_end_stiffness:  {value: 100 MN/m,   source: "[D] as uic_screw"}
    drawgear_preload:      {value: 20 kN,      source: "[D] as uic_screw"}
    drawgear_stiffness:    {value: 4 MN/m,     source: "[D] as uic_screw"}
    drawgear_travel:       {value: 60 mm,      source: "[D] as uic_screw"}
    drawgear_end_stiffness: {value: 50 MN/m,   source: "[D] as uic_screw"}
    screw_stiffness:       {value: 40 MN/m,    source: "[D] as uic_screw"}
    drawgear_hysteresis:   {value: 0,          source: "no rate dependence"}
    drawgear_lock_stiffness: {value: 300 MN/m, source: "unused (beta = 0)"}
    drawgear_damping:      {value: 40 kN.s/m,  source: "[D] small viscous term"}
    pretension:            {value: 0 kN,       source: "[D]"}
    slack:                 {value: 10 mm,      source: "[D]"}
    breaking_load:         {value: 850 kN,     source: "[L] EN 15566"}
uic_static_buffers:
  kind: uic_static_buffers
  description: the paper's comparison model (TSDYN-like) - velocity-independent buffers (no Maxwell elements, no friction), draw gear as uic_screw with its friction hysteresis
  params:
    buffer_preload:        {value: 20 kN,      source: "[D] as uic_screw"}
    buffer_preload_onset:  {value: 0.5 mm,     source: "[D] as uic_screw"}
    buffer_stiffness:      {value: 2.3 MN/m,   source: "[D] as uic_screw"}
    buffer_stroke:         {value: 105 mm,     source: "[V] EN 15551"}
    buffer_end_stiffness:  {value: 100 MN/m,   source: "[D] as uic_screw"}
    drawgear_preload:      {value: 20 kN,      source: "[D] as uic_screw"}
    drawgear_stiffness:    {value: 4 MN/m,     source: "[D] as uic_screw"}
    drawgear_travel:       {value: 60 mm,      source: "[D] as uic_screw"}
    drawgear_end_stiffness: {value: 50 MN/m,   source: "[D] as uic_screw"}
    screw_stiffness:       {value: 40 MN/m,    source: "[D] as uic_screw"}
    drawgear_hysteresis:   {value: 0.2,        source: "[D] as uic_screw"}
    drawgear_lock_stiffness: {value: 300 MN/m, source: "[D] as uic_screw"}
    drawgear_damping:      {value: 20 kN.s/m,  source: "[D] as uic_screw (also the buffers' small viscous term)"}
    pretension:            {value: 0 kN,       source: "[D]"}
    slack:                 {value: 10 mm,      source: "[D]"}
    breaking_load:         {value: 850 kN,     source: "[L] EN 15566"}
linear:
  kind: linear
  description: textbook verification coupling - linear spring and linear damper outside a free slack, the same both ways
  params:
    stiffness:             {value: 5 MN/m,     source: "[D] order of a freight coupling (verification cases set their own)"}
    damping:               {value: 0 kN.s/m,   source: "[D] undamped by default"}
    slack:                 {value: 0 mm,       source: "[D] no free play by default"}
    breaking_load:         {value: 850 kN,     source: "[L] EN 15566 / UIC 520 screw coupling"}
dac:
  kind: dac
  description: Digital Automatic Coupler, central coupler with elastomer draft gears
  params:
    slack:                      {value: 2 mm,      source: "[D] physics.md 2.3 (1-3 mm)"}
    draftgear_preload:          {value: 30 kN,     source: "[D] physics.md 2.3 (20-50 kN)"}
    draftgear_preload_onset:    {value: 0.5 mm,    source: "[D] keeps the force continuous at contact"}
    draftgear_stiffness_initial: {value: 5 MN/m,   source: "[D] physics.md 2.3"}
    draftgear_stiffness_final:  {value: 20 MN/m,   source: "[D] physics.md 2.3"}
    draftgear_knee:             {value: 30 mm,     source: "[D]"}
    draftgear_stroke:           {value: 55 mm,     source: "[D] physics.md 2.3 (50-60 mm)"}
    draftgear_end_stiffness:    {value: 100 MN/m,  source: "[D]"}
    unloading_ratio:            {value: 0.6,       source: "[D] physics.md 2.3 (0.5-0.7)"}
    lock_stiffness:             {value: 1000 MN/m, source: "[D] stick stiffness of the draft gears' friction element: the friction force reverses over 2 beta F / k (0.2 mm at 400 kN); exact variant only"}
    damping:                    {value: 20 kN.s/m, source: "[D]"}
    breaking_load:              {value: 1000 kN,   source: "[D/L] physics.md 2.3"}
