"""The work of the two commands still written in two halves, ``mesh bench`` and ``mesh reproduce``, imported
by :func:`mesh.cli.lazy.call` when they run; every other command's work is in its own body."""
