"""``python -m benchmarks`` from a checkout: the same as ``continuumkit bench``.

The benchmark cases live in ``continuumkit.bench`` so that an installed package can run them.
"""

import sys

from continuumkit.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", *sys.argv[1:]]))
