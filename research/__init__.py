"""Research tools of DifNav, outside the installed packages (colcon does not build or install
them, and no package module imports them): the stop studies, the landmark analysis, the research
extension of the policy (experiment levers and diagnosis controls), probes and the recipes of the
experiments. See README.md. Run from the repository root: `python -m research.<module> ...`."""
