"""Tracking-stage micro-benchmarks (`lfd-daemon bench`); the stages themselves live in
`session` (per-frame core) and `perception`."""
