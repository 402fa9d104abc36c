"""``python -m dgseg``: the ``dgseg`` command (see :mod:`dgseg.cli`)."""

import sys

from . import interrupt

if __name__ == "__main__":
    interrupt.hold()  # until main() handles SIGINT/SIGTERM: a stop during the imports is kept

from .cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
