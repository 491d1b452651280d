"""Regenerate the README's figure from its gallery script (run from the repository root):

    python docs/readme_figure.py

The README shows docs/_static/readme_figure.png, the figure of docs/examples/plot_02_rank_and_authority.py;
tests/test_readme.py checks that the image exists and that the README names that script.
"""

from __future__ import annotations

import os
import runpy
from pathlib import Path

DOCS = Path(__file__).resolve().parent
SCRIPT = DOCS / "examples" / "plot_02_rank_and_authority.py"
FIGURE = DOCS / "_static" / "readme_figure.png"


def main() -> Path:
    os.environ["MPLBACKEND"] = "Agg"
    import matplotlib.pyplot as plt

    plt.show = lambda *args, **kwargs: None  # the script ends with plt.show(); keep its figure open
    runpy.run_path(str(SCRIPT), run_name="__main__")
    FIGURE.parent.mkdir(exist_ok=True)
    plt.gcf().savefig(FIGURE, dpi=90)
    return FIGURE


if __name__ == "__main__":
    print(main())
