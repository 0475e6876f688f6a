"""Studies that compose the layers below: the DAgger protocol (`dagger`: rounds that collect,
fine-tune and evaluate; the pipeline demonstrations -> BC -> rounds -> final) and the ablation
study (`ablations`). Nothing below experiments imports it."""
