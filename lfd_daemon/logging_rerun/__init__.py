"""Rerun logging: entity paths (DESIGN.md, Rerun), the blueprint, one log call per message."""
