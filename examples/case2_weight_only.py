"""The paper's case study 2: lift a 5 N sphere against its weight alone.

Solves ``case2_weight_only.toml`` next to this script, prints the grasp, and
writes the result JSON and a standalone 3-D page.
"""

from __future__ import annotations

from _common import run_case

if __name__ == "__main__":
    run_case("case2_weight_only", "case 2: the weight alone", __doc__)
