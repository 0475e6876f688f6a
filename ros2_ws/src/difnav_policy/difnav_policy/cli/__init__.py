"""The command lines of the library modules: each module here parses arguments and calls the
library (training, evaluation, data). Nothing in the package imports them; setup.py's entry
points and `python -m difnav_policy.cli.<name>` run them."""
