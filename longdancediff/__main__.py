"""`python -m longdancediff`: the same command line as the `longdancediff` console script (see `nbs/12_cli.ipynb`).

This one file is not exported from a notebook: nbdev writes a module per notebook and cannot keep a second one."""
import sys

from longdancediff.cli import main

if __name__ == "__main__": sys.exit(main())
