"""``python -m mesh.cli``: the same as the ``mesh`` console script."""

from mesh.cli import main

main()
