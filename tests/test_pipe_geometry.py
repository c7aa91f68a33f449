"""The pipe's wall as boxes (cell.model.pipe_wall_pieces): the bore's polygon and its corners,
the chamfer at the mouth, measured by SceneGraph's signed distance to points; the scenario keys
task.bore_segments and task.chamfer, and rod_insertion_tight.yaml."""

import numpy as np
import pytest
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from conftest import scenario_path
from partial_servo.cell.model import CellGeometry, _add_pipe, add_anchor_frames
from partial_servo.scenario import ScenarioError, load_scenario

TOP = 0.3  # the pipe's upper end above the floor [m]; the pipe stands upright here
BORE, OUTER = 0.00525, 0.010


def distance_to_wall(**options):
    """p (3,) in W -> the signed distance [m] from p to the nearest wall box (> 0: free)."""
    params = CellGeometry(
        r=0.35,
        p_WT=(0.0, 0.0, TOP),
        axis_offset=(0.0, 0.0),
        base_position=(-0.65, 0.0, 0.0),
        alpha_d=0.0,
        beta_d=0.0,
        pipe_length=0.12,
        bore_radius=BORE,
        outer_radius=OUTER,
        width=64,
        height=64,
        f=500.0,
        **options,
    )
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    add_anchor_frames(plant, params)  # the pipe is welded at the station's frame goal
    _add_pipe(plant, params, (0.15, 0.45, 0.85))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()

    def distance(p):
        # The query object refers into the diagram's context: evaluate it while both are alive
        # (a QueryObject kept past its context is a dangling reference, and crashes).
        query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
        return min(result.distance for result in query.ComputeSignedDistanceToPoint(np.asarray(p, float)))

    distance.keep_alive = (diagram, context, scene_graph)
    return distance


def at(radius, angle, depth):
    return [radius * np.cos(angle), radius * np.sin(angle), TOP - depth]


@pytest.mark.parametrize("segments", [16, 96])
def test_the_bore_is_a_polygon_of_inradius_bore_radius_whose_corners_stand_out_by_the_secant(segments):
    distance = distance_to_wall(bore_segments=segments)
    corner = np.pi / segments
    for depth in (0.005, 0.06):
        assert distance(at(BORE - 1e-4, 0.0, depth)) == pytest.approx(1e-4, abs=1e-9)  # a flat
        assert distance(at(BORE + 1e-5, 0.0, depth)) < 0.0
        # At a corner the bore reaches b / cos(pi / n): 0.10 mm beyond the flats for 16 pieces
        # (a third of a 0.3 mm clearance), 2.8 um for 96.
        beyond = BORE / np.cos(corner) - BORE
        assert distance(at(BORE + 0.5 * beyond, corner, depth)) > 0.0
        assert distance(at(BORE + 1.5 * beyond, corner, depth)) < 0.0
    assert (BORE / np.cos(np.pi / 96) - BORE) < 0.02 * 0.00025  # 96 pieces: 1 % of a 0.25 mm clearance


def test_a_chamfer_widens_the_bore_by_its_size_at_the_mouth_at_45_degrees():
    chamfer = 0.0005
    distance = distance_to_wall(bore_segments=96, chamfer=chamfer)
    for depth in (0.0001, 0.00025, 0.0004):
        free = BORE + chamfer - depth  # the cone's radius at this depth
        # 0.05 mm inside the cone, at 45 degrees: 0.035 mm from it; 0.05 mm beyond: in the wall.
        assert distance(at(free - 5e-5, 0.0, depth)) == pytest.approx(5e-5 / np.sqrt(2.0), rel=1e-6)
        assert distance(at(free + 5e-5, 0.0, depth)) < 0.0
    # Below the chamfer the bore is the plain one, and the outside of the pipe is unchanged.
    assert distance(at(BORE - 1e-4, 0.0, 0.002)) == pytest.approx(1e-4, abs=1e-9)
    assert distance(at(OUTER + 1e-4, 0.0, 0.0002)) == pytest.approx(1e-4, abs=1e-9)
    without = distance_to_wall(bore_segments=96)
    assert without(at(BORE + 2e-4, 0.0, 0.0001)) < 0.0  # no chamfer: the wall there


def test_the_default_pipe_is_todays_16_pieces_without_a_chamfer():
    task = load_scenario(scenario_path("rod_insertion.yaml")).task
    assert (task.bore_segments, task.chamfer) == (16, 0.0)


def test_the_tight_file_has_a_quarter_millimetre_of_clearance_and_a_fine_bore():
    scenario = load_scenario(scenario_path("rod_insertion_tight.yaml"))
    assert scenario.task.clearance == pytest.approx(0.00025)
    assert scenario.task.bore_segments >= 96 and scenario.task.chamfer == pytest.approx(0.0005)
    changed = load_scenario(scenario_path("rod_insertion_tight.yaml"), ["task.chamfer=0", "task.bore_segments=32"])
    assert (changed.task.chamfer, changed.task.bore_segments) == (0.0, 32)  # public --set paths


@pytest.mark.parametrize(
    "override, message",
    [
        ("task.chamfer=-0.001", "task.chamfer must lie in"),
        ("task.chamfer=0.003", "task.chamfer must lie in"),
        ("task.chamfer=nan", "task.chamfer"),
        ("task.bore_segments=4", "task.bore_segments must lie in [8, 256]; got 4"),
        ("task.bore_segments=1000", "task.bore_segments must lie in [8, 256]; got 1000"),
    ],
)
def test_bad_geometry_is_refused_with_its_key(override, message):
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_scenario(scenario_path("rod_insertion.yaml"), [override])
