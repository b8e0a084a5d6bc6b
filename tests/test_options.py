"""One options tree, validated in one place: every [solve] key maps to an option and back."""

from __future__ import annotations

from dataclasses import fields

import pytest

from graspopt import PostureOptions, ProblemError, SolveOptions, Stage1Options
from graspopt.model.options import SOLVE_KEYS


def test_every_solve_key_names_an_existing_option():
    names = {"stage1": {f.name for f in fields(Stage1Options)}, "stage2": {f.name for f in fields(PostureOptions)}}
    names["both"] = names["stage1"] & names["stage2"]
    names["solve"] = {f.name for f in fields(SolveOptions)}
    for key, (where, attr) in SOLVE_KEYS.items():
        assert attr in names[where], key


def test_the_table_round_trips():
    table = {"starts": 3, "seed": 7, "posture_objective": "sum_squares", "torque_limits": False, "clearance": 0.002}
    opts = SolveOptions.from_table(table, n_contacts=2, posture=True)
    assert opts.stage1.seed == opts.stage2.seed == 7
    assert opts.stage2.objective == "sum_squares" and opts.stage2.torque_limits is False
    again = SolveOptions.from_table(opts.to_dict(), n_contacts=2, posture=True)
    assert again == opts


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: PostureOptions(objective="typo"), "solve.posture_objective"),
        (lambda: PostureOptions(starts=0), "solve.posture_starts"),
        (lambda: PostureOptions(effort_fraction=1.5), "solve.effort_fraction"),
        (lambda: PostureOptions(effort_fraction=0.0), "solve.effort_fraction"),
        (lambda: PostureOptions(torque_limits="yes"), "solve.torque_limits"),
        (lambda: Stage1Options(n_contacts=1), "solve.contacts"),
        (lambda: Stage1Options(chart="polar"), "solve.coordinates"),
        (lambda: Stage1Options(seed=-1), "solve.seed"),
        (lambda: SolveOptions(posture=1), "solve.posture"),
        # issue 19: the accepted ranges hold for options built in code too (a seed of 2**32 exited 1 in scipy)
        (lambda: Stage1Options(seed=2**32), "solve.seed"),
        (lambda: Stage1Options(starts=1001), "solve.starts"),
        (lambda: Stage1Options(n_contacts=17), "solve.contacts"),
        (lambda: Stage1Options(min_normal_force=1e8), "solve.min_normal_force"),
        (lambda: Stage1Options(min_contact_distance_m=11.0), "solve.min_contact_distance"),
        (lambda: PostureOptions(clearance_m=1e300), "solve.clearance"),
        (lambda: PostureOptions(manipulability_floor=2.0), "solve.manipulability_floor"),
    ],
)
def test_bad_options_name_their_problem_file_key(make, field):
    """Options built in code are validated as a problem file's are (PostureOptions used to accept any objective)."""
    with pytest.raises(ProblemError) as exc:
        make()
    assert exc.value.field == field
    assert exc.value.value is not None or field == "solve.posture"
