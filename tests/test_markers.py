"""The recording's markers: each marker system on fixed inputs draws the
objects it should, where it should, in the recorded animation; the station
wires them to the controller's view (the estimator), the plan and the pushes."""

import meshcat_recording
import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator

from bruce_drake.config import load_scenario
from bruce_drake.station import build_station
from bruce_drake.systems import markers
from bruce_drake.systems.markers import (
    LIFT,
    ComMarker,
    MarkerConfig,
    ModeLabel,
    PushMarkers,
    SupportPolygonMarker,
    WalkingPlanMarkers,
    convex_hull_2d,
)
from bruce_drake.systems.pushes import Push
from bruce_drake.systems.walking.gait import GaitTiming, plan_footsteps
from bruce_drake.systems.walking.planner import WalkingPlan

FPS = 32.0


@pytest.fixture
def canvas(meshcat):
    """The session's Meshcat, cleared of markers and of any recording."""
    meshcat.Delete(markers.PREFIX)
    meshcat.DeleteRecording()
    yield meshcat
    meshcat.StopRecording()
    meshcat.Delete(markers.PREFIX)
    meshcat.DeleteRecording()


def record(meshcat, system, inputs: dict, until: float):
    """Runs ``system`` alone with its inputs fixed (name -> value) from t = 0
    to ``until`` while recording; returns what the page holds."""
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(context, value)
    simulator.Initialize()
    meshcat.StartRecording(FPS, False)
    simulator.AdvanceTo(until)
    meshcat.StopRecording()
    return meshcat_recording.of(meshcat)


def standing_state(model, offset=(0.1, -0.05, 0.0)):
    q = model.q_nominal.copy()
    q[model.base_q_start + 4: model.base_q_start + 7] += offset
    return np.concatenate([q, np.zeros(model.plant.num_velocities())])


def test_convex_hull_2d():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    hull = convex_hull_2d(square)
    assert sorted(hull) == [0, 1, 2, 3]  # the inner point dropped
    # Counter-clockwise: the signed area is positive.
    p = square[hull]
    assert 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]) == pytest.approx(1.0)
    assert sorted(convex_hull_2d(np.array([[0, 0], [1, 0], [2, 0]]))) == [0, 2]  # collinear: the ends
    assert convex_hull_2d(np.array([[0.3, 0.1]])) == [0]
    assert convex_hull_2d(np.array([[0.3, 0.1], [0.3, 0.1]])) == [0]
    assert convex_hull_2d(np.zeros((0, 2))) == []


def test_com_marker_draws_the_states_com_and_its_ground_projection(canvas, paper_model):
    m = paper_model
    x = standing_state(m)
    rec = record(canvas, ComMarker(canvas, m, 1.0 / FPS), {"state": x}, 0.2)
    com = m.com_position(x[: m.plant.num_positions()])
    for name in ("position", "projection", "plumb"):
        assert canvas.HasPath(f"{markers.COM}/{name}")
        assert f"{markers.COM}/{name}" in rec.objects
    t = 0.125
    np.testing.assert_allclose(rec.value(f"{markers.COM}/position", "position", t), com, atol=1e-9)
    np.testing.assert_allclose(rec.value(f"{markers.COM}/projection", "position", t), [com[0], com[1], LIFT],
                               atol=1e-9)
    # The plumb line: a unit cylinder between them, scaled to the CoM's height.
    np.testing.assert_allclose(rec.value(f"{markers.COM}/plumb", "scale", t), [1, 1, com[2] - LIFT], atol=1e-9)
    np.testing.assert_allclose(rec.value(f"{markers.COM}/plumb", "position", t)[2], 0.5 * (com[2] + LIFT))
    # Drawn at the recording's rate, not every step: one key per frame.
    assert len(rec.tracks[f"{markers.COM}/position"]["position"]) == pytest.approx(0.2 * FPS, abs=1)


@pytest.mark.parametrize("contacts, edges, points", [
    ([1, 1, 1, 1], 4, 4),  # both feet: a quadrilateral
    ([1, 1, 0, 0], 1, 2),  # the right foot (a line foot): one segment, toe to heel
    ([0, 1, 0, 0], 0, 1),  # one heel: a point
    ([0, 0, 0, 0], 0, 0),  # in the air: nothing
])
def test_support_polygon_is_the_hull_of_the_contacts_in_contact(canvas, paper_model, contacts, edges, points):
    m = paper_model
    x = standing_state(m)
    system = SupportPolygonMarker(canvas, m, 1.0 / FPS)
    rec = record(canvas, system, {"state": x, "contact_state": np.array(contacts, float)}, 0.1)
    t = 0.0625
    visible_edges = [k for k in range(4) if rec.value(f"{markers.SUPPORT}/edge_{k}", "visible", t)]
    visible_points = [k for k in range(4) if rec.value(f"{markers.SUPPORT}/point_{k}", "visible", t)]
    assert visible_edges == list(range(edges))
    assert visible_points == list(range(points))
    p = m.contact_positions(x[: m.plant.num_positions()])[np.array(contacts) > 0.5]
    drawn = np.array([rec.value(f"{markers.SUPPORT}/point_{k}", "position", t) for k in visible_points])
    if points:  # each contact point in contact is a vertex (lifted by LIFT)
        for q in p:
            assert np.min(np.linalg.norm(drawn - (q + [0, 0, LIFT]), axis=1)) < 1e-9
    lengths = [rec.value(f"{markers.SUPPORT}/edge_{k}", "scale", t)[0] for k in visible_edges]
    if edges == 4:  # the perimeter of the rectangle of the four points
        hull = p[convex_hull_2d(p[:, :2])]
        perimeter = np.sum(np.linalg.norm(hull - np.roll(hull, -1, axis=0), axis=1))
        assert sum(lengths) == pytest.approx(perimeter, abs=1e-9)
    if edges == 1:
        assert lengths[0] == pytest.approx(np.linalg.norm(p[0] - p[1]), abs=1e-9)


@pytest.fixture(scope="module")
def walk_plan(paper_model):
    feet = {"r": np.array([0.0, -0.075, 0.0]), "l": np.array([0.0, 0.075, 0.0])}
    timing = GaitTiming(start_time=0.2, swing_duration=0.24, double_support_duration=0.04, quantum=0.04)
    gait = plan_footsteps(feet, (0.2, 0.0, 0.0), 1.0, timing)
    return WalkingPlan(gait, None, 0.3, 0.04)  # the feet need no CoM solution


def test_plan_markers_show_the_next_footsteps_and_the_swing_path(canvas, paper_model, walk_plan):
    gait = walk_plan.gait
    config = MarkerConfig(footsteps_per_side=2, swing_samples=9)
    sole = (paper_model.params.heel[0], paper_model.params.toe[0])
    system = WalkingPlanMarkers(canvas, sole, 1.0 / FPS, config)
    end = gait.end_time + 0.2
    rec = record(canvas, system, {"plan": AbstractValue.Make(walk_plan)}, end)
    t = 10 / FPS  # the first step swings
    step = gait.step_at(t)
    assert step is not None and step.index == 0
    mine = [s for s in gait.steps if s.side == step.side and s.t_touchdown > t]
    for k in range(2):
        path = f"{markers.FOOTSTEPS}/{step.side}_{k}"
        assert rec.value(path, "visible", t) is True
        expected = system.footstep_pose(mine[k].target).translation()
        np.testing.assert_allclose(rec.value(path, "position", t), expected, atol=1e-9)
    # The swing path: from the step's start to its target, its apex in the middle.
    path = [np.array(rec.value(f"{markers.SWING}/{k}", "position", t)) for k in range(9)]
    np.testing.assert_allclose(path[0][:2], step.start[:2], atol=1e-9)
    np.testing.assert_allclose(path[-1][:2], step.target[:2], atol=1e-4)
    assert path[4][2] == pytest.approx(0.04 + LIFT, abs=1e-9)
    # Once the walk is over, no footstep is left to show.
    after = gait.end_time + 0.1
    for side in ("r", "l"):
        assert rec.value(f"{markers.FOOTSTEPS}/{side}_0", "visible", after) is False
    assert rec.value(f"{markers.SWING}/0", "visible", after) is False


def test_push_arrows_show_while_a_push_acts(canvas, paper_model):
    m = paper_model
    plant = m.plant
    push = Push(time=0.1, duration=0.02, force=[0.0, 30.0, 0.0], point=[0.0, 0.0, 0.05], body="base")
    config = MarkerConfig(push_min_shown_s=0.25)
    system = PushMarkers(canvas, plant, [push], 1.0 / FPS, config)
    X_WB = RigidTransform(RollPitchYaw(0.0, 0.0, 0.3), [0.2, 0.1, 0.4])
    poses = [RigidTransform() for _ in range(plant.num_bodies())]
    poses[int(m.base_body.index())] = X_WB
    rec = record(canvas, system, {"body_poses": AbstractValue.Make(poses)}, 0.5)
    path = f"{markers.PUSHES}/push_0"
    assert canvas.HasPath(f"{path}/head") and canvas.HasPath(f"{path}/shaft")
    assert rec.value(path, "visible", 0.0625) is False
    shown = [t for t in np.arange(1, 16) / FPS if rec.value(path, "visible", t)]
    assert shown[0] == pytest.approx(0.125)  # the first frame after the push starts at 0.1 s
    assert shown[-1] < 0.1 + 0.25 and len(shown) >= 7  # held 0.25 s, though the push lasts 20 ms
    np.testing.assert_allclose(rec.value(path, "position", 0.125), X_WB.multiply([0, 0, 0.05]), atol=1e-9)
    # The arrow's +z (its shaft, towards its tip) is the force's direction.
    x, y, z, w = rec.value(path, "quaternion", 0.125)
    from pydrake.common.eigen_geometry import Quaternion

    axis = RigidTransform(Quaternion(w, x, y, z), [0, 0, 0]).rotation().matrix()[:, 2]
    np.testing.assert_allclose(axis, [0, 1, 0], atol=1e-9)
    assert rec.value(path, "visible", 0.4) is False


def test_mode_label_shows_the_current_mode(canvas, paper_model):
    m = paper_model
    x = standing_state(m)
    system = ModeLabel(canvas, m, ("balance", "walk"), 1.0 / FPS)
    rec = record(canvas, system, {"state": x, "mode": np.array([1.0])}, 0.1)
    walk, balance = system.path("walk"), system.path("balance")
    assert canvas.HasPath(walk) and canvas.HasPath(balance)
    # A textured plate: the label's picture travels inside the page.
    resources = rec.objects[walk]["object"]["object"]["resources"]
    assert any(v.startswith("data:image/png;base64,") for v in resources.values())
    assert rec.value(walk, "visible", 0.0625) is True
    assert rec.value(balance, "visible", 0.0625) is False
    base = m.base_pose(x[: m.plant.num_positions()]).translation()
    np.testing.assert_allclose(rec.value(walk, "position", 0.0625)[:2], base[:2], atol=1e-9)
    # Unconnected, the first label.
    rec = record(canvas, ModeLabel(canvas, m, ("balance", "walk"), 1.0 / FPS), {"state": x}, 0.1)
    assert rec.value(balance, "visible", 0.0625) is True
    assert rec.value(walk, "visible", 0.0625) is False
    with pytest.raises(ValueError):
        ModeLabel(canvas, m, (), 1.0 / FPS)


def _sources(station, system_name: str) -> dict:
    """{input port name: (source system, source port)} of a named system."""
    out = {}
    for (dst, i), (src, o) in station.diagram.connection_map().items():
        if dst.get_name() == system_name:
            out[dst.get_input_port(i).get_name()] = (src.get_name(), src.get_output_port(o).get_name())
    return out


def test_station_draws_the_controllers_view(meshcat):
    """CoM, support polygon and label read the controller's state (the
    estimator's); contact forces come from the simulator; a walk's plan
    from its planner; pushes from the simulated plant's poses."""
    station = build_station(load_scenario("examples/walk_closed.yaml", ["controller.plan_worker=false"]),
                            meshcat=meshcat, log=False)
    station.close()
    assert _sources(station, "com_marker") == {"state": ("estimator", "estimated_state")}
    assert _sources(station, "support_marker") == {"state": ("estimator", "estimated_state"),
                                                   "contact_state": ("estimator", "contact_state")}
    assert _sources(station, "plan_markers") == {"plan": ("walking_plan", "plan")}
    assert _sources(station, "mode_label")["state"] == ("estimator", "estimated_state")
    names = {station.diagram.GetSystems()[i].get_name() for i in range(len(station.diagram.GetSystems()))}
    assert "push_markers" not in names  # no pushes in this scenario
    contact = [s for s in station.diagram.GetSystems() if type(s).__name__ == "ContactVisualizer"]
    assert len(contact) == 1
    assert _sources(station, contact[0].get_name())["contact_results"] == ("robot", "contact_results")

    push = build_station(load_scenario("examples/push_recovery.yaml", ["controller.worker_process=false"]),
                         meshcat=meshcat, log=False)
    push.close()
    assert _sources(push, "push_markers") == {"body_poses": ("robot", "body_poses")}
    assert "plan_markers" not in {s.get_name() for s in push.diagram.GetSystems()}

    off = build_station(load_scenario("examples/stand.yaml", ["outputs.markers=false"]), meshcat=meshcat, log=False)
    assert not any(s.get_name().endswith("_marker") for s in off.diagram.GetSystems())


def test_marker_objects_are_remade_on_initialization(canvas, paper_model):
    """A second run on the same Meshcat starts from its own objects (a stale
    marker of another scenario is deleted)."""
    canvas.SetObject(f"{markers.COM}/stale", markers.Sphere(0.01))
    record(canvas, ComMarker(canvas, paper_model, 1.0 / FPS), {"state": standing_state(paper_model)}, 0.05)
    assert not canvas.HasPath(f"{markers.COM}/stale")
    assert canvas.HasPath(f"{markers.COM}/position")
