"""``python -m mmocap``: the same command line as the ``mmocap`` script."""

from mmocap.cli import main

main()
