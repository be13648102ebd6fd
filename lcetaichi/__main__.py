"""``python -m lcetaichi`` is the ``lcetaichi`` command."""

import sys

from lcetaichi.cli import main

sys.exit(main())
