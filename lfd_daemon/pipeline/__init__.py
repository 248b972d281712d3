"""Stages wired in flow order: tracking (pure), the offline `process` run, run files."""
