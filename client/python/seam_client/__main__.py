"""``python3 -m seam_client --target HOST:PORT``: the demo loop of seam_client.main."""

import sys

from seam_client import main

sys.exit(main())
