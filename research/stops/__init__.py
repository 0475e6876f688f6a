"""The stop studies: replays of stop rules on never-stop traces (stop_rules), paired comparisons
of two checkpoints' runs (compare) and of DAgger rounds (rounds), the stop signals of
checkpoints on recorded rollouts (stop_signals) and a learned first-passage stop (stop_hazard)."""
