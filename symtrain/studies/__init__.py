"""Studies over many runs: population generator, resumable study runner, composition
optimisation (GNA).  May import every stage below it (core ... simulation)."""
