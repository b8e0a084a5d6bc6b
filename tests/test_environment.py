"""The object where the robot sees it: world_T_object, a table, an approach cone.

Every posture is re-checked here with Pinocchio and coal on the bundled URDF
(the table as coal's half-space), the approach angle from the result's base
pose, and the world block of the result JSON against the object-frame numbers.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import replace

import coal
import numpy as np
import pinocchio as pin
import pytest

from graspopt import GraspSolver, Problem, ProblemError
from graspopt.model.cases import case_study
from graspopt.model.environment import environment_from_dict
from graspopt.rotations import rotation_rpy

TABLE_Z = 0.0  # through the sphere's centre: the hand must stay in the upper half
APPROACH = {"axis": [0.0, 0.0, -1.0], "max_angle_deg": 20.0, "hand_axis": [0.0, 0.0, 1.0]}
PLACED = {"position": [0.4, 0.1, 0.2], "rpy": [0.3, -0.2, 1.0]}


@functools.cache
def solved(name: str):
    """Case 2 with one environment part, solved once."""
    env = {
        "table": {"table": {"point": [0.0, 0.0, TABLE_Z], "normal": [0.0, 0.0, 1.0]}},
        "approach": {"approach": APPROACH},
        "placed": {"world_T_object": PLACED},
    }[name]
    problem = replace(case_study("case2_weight_only"), environment=environment_from_dict(env))
    return GraspSolver().solve(problem)


@functools.cache
def _geometry(urdf: str):
    model = pin.buildModelFromUrdf(urdf)
    return model, pin.buildGeomFromUrdf(model, urdf, pin.COLLISION)


def _lowest_above_plane(urdf: str, post: dict, normal: np.ndarray, offset: float) -> float:
    """coal: the least signed distance of the URDF's collision geometry to the half-space ``n . p <= d``."""
    model, geom = _geometry(urdf)
    data, gdata = model.createData(), pin.GeometryData(geom)
    q = np.array(post["q"])
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    T = np.array(post["base_transform"])
    world = pin.SE3(T[:3, :3], T[:3, 3])
    plane = coal.Halfspace(normal, offset)
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    out = math.inf
    for k, obj in enumerate(geom.geometryObjects):
        M = world * gdata.oMg[k]
        d = coal.distance(
            obj.geometry,
            coal.Transform3s(M.rotation, M.translation),
            plane,
            coal.Transform3s(),
            req,
            coal.DistanceResult(),
        )
        out = min(out, float(d))
    return out


def test_no_part_of_the_hand_crosses_the_table():
    res = solved("table")
    assert res.status == "success", res.message
    js = json.loads(res.to_json())
    assert js["problem"]["environment"]["table"] == {"point": [0.0, 0.0, TABLE_Z], "normal": [0.0, 0.0, 1.0]}
    for post in js["postures"]:
        urdf = js["problem"]["gripper"]["urdf"]
        assert _lowest_above_plane(urdf, post, np.array([0.0, 0.0, 1.0]), TABLE_Z) >= -2e-4


def test_the_hand_approaches_within_its_cone():
    res = solved("approach")
    assert res.status == "success", res.message
    for post in json.loads(res.to_json())["postures"]:
        z = np.array(post["base_transform"])[:3, :3] @ np.array(APPROACH["hand_axis"])
        angle = math.degrees(math.acos(float(np.clip(z @ np.array(APPROACH["axis"]), -1, 1))))
        assert angle <= APPROACH["max_angle_deg"] + 1e-6


def test_world_T_object_turns_gravity_and_reports_the_world():
    """The sphere's least force does not depend on where it sits; the task's gravity is the world's, the
    result's world block is the object-frame answer moved by world_T_object."""
    res = solved("placed")
    assert res.status == "success", res.message
    assert res.contacts.objective == pytest.approx(13.8982, abs=1e-4)
    R, t = rotation_rpy(PLACED["rpy"]), np.array(PLACED["position"])
    mass = res.problem.object.mass_kg
    np.testing.assert_allclose(res.external_wrench[:3], R.T @ (mass * np.array([0.0, 0.0, -9.81])), atol=1e-12)
    js = json.loads(res.to_json())
    T = np.array(js["world"]["world_T_object"])
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
    for c, w in zip(js["contacts"], js["world"]["contacts"], strict=True):
        np.testing.assert_allclose(w["point"], R @ np.array(c["point"]) + t, atol=1e-12)
        np.testing.assert_allclose(w["force"], R @ np.array(c["force"]), atol=1e-12)
    for post, world in zip(js["postures"], js["world"]["world_T_base"], strict=True):
        np.testing.assert_allclose(world, T @ np.array(post["base_transform"]), atol=1e-12)


def test_a_placed_box_matches_the_box_under_turned_gravity():
    """A box tilted by world_T_object (gravity in the world) holds as the upright box with gravity R^T g."""
    base = {"contact": {"model": "hard", "mu": 0.6}, "solve": {"contacts": 3, "posture": False}}
    box = {"shape": "box", "size": [0.06, 0.08, 0.1], "mass": 0.4}
    rpy = [0.4, 0.2, -0.7]
    a = Problem.from_dict({**base, "object": box, "environment": {"world_T_object": {"rpy": rpy}}})
    g = rotation_rpy(rpy).T @ np.array([0.0, 0.0, -9.81])
    b = Problem.from_dict({**base, "object": box, "task": {"gravity": g.tolist()}})
    solver = GraspSolver()
    ra, rb = solver.solve(a), solver.solve(b)
    assert ra.status == rb.status == "success"
    assert ra.contacts.objective == pytest.approx(rb.contacts.objective, rel=1e-6)


@pytest.mark.parametrize(
    ("env", "field"),
    [
        ({"world_T_object": [[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}, "environment.world_T_object"),
        ({"approach": {"max_angle_deg": 10}}, "environment.approach.axis"),
        ({"approach": {"axis": [0, 0, 1], "max_angle_deg": 200}}, "environment.approach.max_angle_deg"),
        ({"table": {"normal": [0, 0, 0]}}, "environment.table.normal"),
        ({"tabel": {}}, "environment"),
    ],
)
def test_bad_environments_name_their_field(env, field):
    with pytest.raises(ProblemError) as err:
        Problem.from_dict({"object": {"shape": "sphere", "radius": 0.05, "mass": 0.5}, "environment": env})
    assert err.value.field.startswith(field)
