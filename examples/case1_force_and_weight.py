"""The paper's case study 1: hold a 5 N sphere against 10 N along +Y.

Solves ``case1_force_and_weight.toml`` next to this script, prints the grasp,
and writes the result JSON and a standalone 3-D page.
"""

from __future__ import annotations

from _common import run_case

if __name__ == "__main__":
    run_case("case1_force_and_weight", "case 1: 10 N along +Y while lifting the weight", __doc__)
