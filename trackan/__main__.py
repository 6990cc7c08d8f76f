"""``python -m trackan``."""

from trackan.cli import main

main()
