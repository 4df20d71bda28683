"""Stand-alone runner scripts for the reference simulators (run in subprocesses, never imported)."""
