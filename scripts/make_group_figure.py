"""The picture of a `together` group on the many-egos results page: the four egos of
``highway3/together4`` driven by SUMO's driver, their HUD frames side by side, after
``--decisions`` decisions of seed ``--seed``. Run:
``.venv/bin/python scripts/make_group_figure.py [--out docs/images/together4.png]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2

from lanesim.env.multi import ManyEgos


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images/together4.png"))
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--decisions", type=int, default=40)
    args = parser.parse_args()
    egos = ManyEgos("highway3/together4", ego_driver="sumo")
    try:
        egos.reset(seed=args.seed)
        for _ in range(args.decisions):
            egos.step({ego: 1 for ego in egos.live})
        picture = egos.group_frame()
    finally:
        egos.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
    print(f"{args.out}: {picture.shape[1]}×{picture.shape[0]} px")


if __name__ == "__main__":
    main()
