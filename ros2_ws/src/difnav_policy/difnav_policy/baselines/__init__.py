"""Bounds for DifNav: oracle, random and forward-only agents (rules in bounds, node in nodes)."""

from .bounds import (KINDS, BoundDecision, ForwardRule, OracleAnswer, OracleFailedError,
                     OracleRule, RandomRule, make_rule, waypoint_at_heading)

__all__ = ["KINDS", "BoundDecision", "ForwardRule", "OracleAnswer", "OracleFailedError",
           "OracleRule", "RandomRule", "make_rule", "waypoint_at_heading"]
