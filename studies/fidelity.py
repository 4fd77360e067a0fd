"""The fidelity guard: the fast simulation settings against the reference, paired by seed.

The guard itself is :mod:`lanesim.experiments.fidelity` (its docstring lists the
criteria); this runs it. Example:
``.venv/bin/python studies/fidelity.py --scenario highway3/dense --seeds 40 --workers 2``.
"""

import sys

from lanesim.experiments.fidelity import get_options, main

if __name__ == "__main__":
    sys.exit(main(get_options()))
