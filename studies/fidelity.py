"""The fidelity guard: the fast simulation settings against the reference, paired by seed.

The guard itself is :mod:`lanesim.experiments.fidelity` (its docstring lists the
criteria and how K spread egos pair with the reference); this runs it. Examples:
``.venv/bin/python studies/fidelity.py --scenario highway3/dense --seeds 40 --workers 2``;
four spread egos in one SUMO, each ego's episode against a single-ego reference one:
``.venv/bin/python studies/fidelity.py --seeds 160 --config
'egos4={"egos":{"count":4,"placement":"spread"}}'``.
"""

import sys

from lanesim.experiments.fidelity import get_options, main

if __name__ == "__main__":
    sys.exit(main(get_options()))
