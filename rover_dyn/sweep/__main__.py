"""``python -m rover_dyn.sweep SPEC --out DIR ...`` (same as ``rover-dyn sweep``)."""
import sys

from . import main

if __name__ == "__main__":
    sys.exit(main())
