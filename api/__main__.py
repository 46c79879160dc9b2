"""``python -m gelsweep.api serve|worker|submit|status|results`` (the same commands as ``gelsweep``)."""

from .cli import main

main()
