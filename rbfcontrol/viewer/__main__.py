"""``python -m rbfcontrol.viewer serve [--port N] [--parent PID]``: the live viewer's meshcat server on
127.0.0.1 only, as :class:`rbfcontrol.viewer.server.Server` starts it (:func:`~.server.main`)."""

import sys

from .server import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
