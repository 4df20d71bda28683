"""What each command does once it runs: one module per command module of :mod:`mesh.cli`, imported by
:func:`mesh.cli.lazy.call` when the command runs, never for its ``--help``."""
