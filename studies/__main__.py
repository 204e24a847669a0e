"""``python -m studies NAME [--quick] [--out DIR]``: the same as ``clearance-hbm study NAME``."""

import sys

from clearance_hbm.cli import main

if __name__ == "__main__":
    sys.exit(main(["study", *sys.argv[1:]]))
