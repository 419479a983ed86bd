"""The task planner against a scripted workcell: target order, success check, neighbours, budget."""

import numpy as np
import pytest

from stablegrasp.config import load_config
from stablegrasp.method import Method
from stablegrasp.perception.detect import Detection
from stablegrasp.policy.agent import Agent
from stablegrasp.task.planner import GraspResult, TaskPlanner
from stablegrasp.world.primitives import PrimitiveResult

CFG = load_config("suspension").replace(action_budget=4, **{"entropy.threshold": 10.0})  # always grasp


class ScriptedCell:
    """Objects as (class, xy); each grasp lifts the object named by the next script entry (or none)."""

    surface_z = 0.0
    surface_bounds = None  # a table

    def __init__(self, objects, script):
        self.objects = dict(enumerate(objects))
        self.script = list(script)
        self.held = None
        self.placed = []
        self.looks = 0

    def look(self):
        self.looks += 1
        return [Detection(i, c, xy, 100, 1e-3, 0.0) for i, (c, xy) in self.objects.items()]

    def move_camera_above(self, xy):
        return None

    def capture(self, xy):
        n = CFG.heightmap.pixels
        hm = np.zeros((n, n), np.float32)
        if any(np.hypot(ox - xy[0], oy - xy[1]) < 0.01 for _, (ox, oy) in self.objects.values()):
            hm[n // 2 - 3:n // 2 + 3, n // 2 - 3:n // 2 + 3] = 0.02
        return hm

    def grasp(self, x, y, z, yaw):
        self.held = self.script.pop(0) if self.script else None
        if self.held is not None:
            self.objects.pop(self.held)
        return GraspResult(True, holding=self.held is not None)

    def push(self, x, y, z, yaw):
        return PrimitiveResult(True)

    def check(self, primitive, x, y, z, yaw):
        return None

    def place_held(self):
        self.placed.append(self.held)


def planner(cell):
    return TaskPlanner(cell, Agent(CFG, Method("ours")), CFG, log=lambda _: None)


SCENE = [("cap", (0.10, 0.0)), ("spring", (0.0, 0.01)), ("shaft", (-0.05, 0.05))]


def test_default_target_is_nearest_the_centre_and_a_grasp_that_removes_it_succeeds():
    cell = ScriptedCell(SCENE, script=[None, 1])
    (report,) = planner(cell).run()
    assert report.class_name == "spring" and report.success
    # the first grasp closed on nothing, so a push came before the second
    assert report.actions == 3 and report.grasps == 2 and report.pushes == 1 and cell.placed == [1]


def test_named_class_and_a_held_neighbour_is_placed_aside():
    cell = ScriptedCell(SCENE, script=[2, 0])
    (report,) = planner(cell).run(target_class="cap")
    assert report.class_name == "cap" and report.success
    assert report.placed_neighbours == 1 and cell.placed == [2, 0]


def test_the_budget_ends_an_attempt():
    cell = ScriptedCell(SCENE, script=[])
    (report,) = planner(cell).run()
    assert not report.success and report.actions == CFG.action_budget
    assert "budget" in report.ended


def test_an_empty_heightmap_at_the_target_means_look_again_then_give_up():
    cell = ScriptedCell(SCENE, script=[])
    cell.capture = lambda xy: np.zeros((CFG.heightmap.pixels,) * 2, np.float32)
    (report,) = planner(cell).run()
    assert report.actions == 0 and "disagree" in report.ended
    assert cell.looks >= 3


@pytest.mark.parametrize("target", [{"target_class": "spoon"}, {"target_id": 17}])
def test_an_unknown_target_gives_no_report(target):
    assert planner(ScriptedCell(SCENE, script=[])).run(**target) == []


def test_a_class_named_by_digits_is_a_class_not_a_perception_id():
    # Blocks' classes are numbers: class "1" is the second object here, and perception's object 1 is of class "0".
    cell = ScriptedCell([("0", (0.0, 0.0)), ("0", (0.05, 0.0)), ("1", (0.1, 0.0))], script=[])
    p = planner(cell)
    assert [d.id for d in p.order(p.look(), target_class="1")] == [2]
    assert [d.id for d in p.order(p.look(), target_id=1)] == [1]


def test_an_action_that_was_refused_or_changed_nothing_is_not_repeated():
    cell = ScriptedCell(SCENE, script=[])  # every grasp misses and the heightmap stays the same
    refused = []

    def grasp(x, y, z, yaw):
        if not refused:
            refused.append((x, y))
            return GraspResult(False, "out of reach")
        return GraspResult(True)

    cell.grasp = grasp
    (report,) = planner(cell).run()
    chosen = [(s.primitive, s.rotation, *s.pixel) for s in report.steps]
    assert report.steps[0].refused == "out of reach"
    assert len(set(chosen)) == len(chosen) == CFG.action_budget


def test_an_action_the_cell_would_refuse_is_passed_over_before_it_costs_one():
    cell = ScriptedCell(SCENE, script=[])
    asked, executed = [], []

    def check(primitive, x, y, z, yaw):  # refuses the first action asked about for each step
        asked.append((x, y, z, yaw))
        return None if len(asked) > 2 * len(executed) + 1 else "no IK solution at tool position"

    def grasp(x, y, z, yaw):
        executed.append((x, y, z, yaw))
        return GraspResult(True, object_detected=True)  # nothing held, but not a miss: grasps go on

    cell.check, cell.grasp = check, grasp
    (report,) = planner(cell).run()
    assert report.actions == CFG.action_budget and all(s.refused is None for s in report.steps)
    assert executed == asked[1::2] and [tuple(s.pose) for s in report.steps] == executed


def test_a_grasp_that_closed_on_nothing_is_followed_by_a_push():
    cell = ScriptedCell(SCENE, script=[])  # the gate always grasps; no grasp holds anything
    closed = []

    def grasp(x, y, z, yaw):  # the fingers meet nothing, then something that slips out, and so on
        closed.append(len(closed) % 2 == 1)
        return GraspResult(True, object_detected=closed[-1])

    cell.grasp = grasp
    (report,) = planner(cell).run()
    assert [(s.primitive, s.missed) for s in report.steps] == [
        ("grasp", True), ("push", False), ("grasp", False), ("grasp", True)]


def test_an_action_that_changed_the_state_may_be_chosen_again():
    cell = ScriptedCell(SCENE, script=[])
    captures = []
    base = cell.capture

    def capture(xy):  # the scene changes after every action (a higher heap each time)
        hm = base(xy)
        captures.append(xy)
        hm[hm > 0] += 0.02 * len(captures)
        return hm

    cell.capture = capture
    p = planner(cell)
    excluded = []
    act = p.agent.act
    p.agent.act = lambda hm, **kw: excluded.append(len(kw["excluded"])) or act(hm, **kw)
    (report,) = p.run()
    assert report.actions == CFG.action_budget and excluded == [0] * CFG.action_budget


def _fixed_grasps(p, pixel):
    """Make the planner's agent grasp at one heightmap pixel every time."""
    from stablegrasp.policy.agent import Action
    from stablegrasp.policy.selection import Decision
    from stablegrasp.primitive import Primitive

    decision = Decision(Primitive.GRASP, 0, *pixel, 0.5)
    p.agent.act = lambda hm, **kw: Action(decision, decision, 0.0, explored=False)


def _class_target_run(cell, target_class, after_grasp):
    """The planner's report on ``cell`` for ``target_class``, every grasp at the heightmap's centre and
    ``after_grasp(cell)`` run after each (what else the grasp did to the scene)."""
    lift = cell.grasp

    def grasp(*pose):
        result = lift(*pose)
        after_grasp(cell)
        return result

    cell.grasp = grasp
    p = planner(cell)
    _fixed_grasps(p, (CFG.heightmap.pixels // 2,) * 2)
    (report,) = p.run(target_class=target_class)
    return report


def test_a_neighbour_held_while_the_target_is_unseen_is_not_the_target():
    n = CFG.heightmap.pixels
    cell = ScriptedCell(SCENE, script=[2])  # the grasp lifts the shaft, a neighbour
    base = cell.capture

    def capture(xy):  # the target at the centre, and a neighbour in a corner
        hm = base(xy)
        hm[2:6, 2:6] = 0.02
        return hm

    cell.capture = capture
    cell.look = lambda: [Detection(i, c, xy, 100, 1e-3, 0.0) for i, (c, xy) in cell.objects.items() if i != 1]
    p = planner(cell)
    first = p.tracker.update([Detection(i, c, xy, 100, 1e-3, 0.0) for i, (c, xy) in cell.objects.items()])
    _fixed_grasps(p, (3, 3))  # on the neighbour
    report = p.pursue(next(d for d in first if d.class_name == "spring"))
    assert not report.success and report.placed_neighbours == 1
    assert report.actions == CFG.action_budget  # it went on at the target's last place
    _fixed_grasps(p, (n // 2, n // 2))  # on the target: now a success
    cell.script = [1]
    assert p.pursue(next(d for d in first if d.class_name == "spring")).success


def test_a_grasp_on_the_target_that_held_a_neighbour_is_not_a_success():
    cell = ScriptedCell(SCENE, script=[2, 1])  # the first grasp lifts the shaft, a neighbour; the second the target
    cell.look = lambda: [Detection(i, c, xy, 100, 1e-3, 0.0) for i, (c, xy) in cell.objects.items() if i != 1]
    p = planner(cell)
    first = p.tracker.update([Detection(i, c, xy, 100, 1e-3, 0.0) for i, (c, xy) in cell.objects.items()])
    n = CFG.heightmap.pixels
    _fixed_grasps(p, (n // 2, n // 2))  # on the target, which the side camera no longer sees
    report = p.pursue(next(d for d in first if d.class_name == "spring"))
    # the wrist camera still saw the target after the first: only the second counts
    assert report.success and report.placed_neighbours == 1 and report.grasps == 2


def test_a_neighbour_held_beside_the_target_s_last_place_is_not_the_target():
    # The target moved off its place unseen (the side camera lost it): the heightmap there shows a
    # neighbour within the centre window, none of it on the target's core. Taking that neighbour
    # leaves nothing the wrist camera saw of the target, so it is not the target.
    n = CFG.heightmap.pixels
    cell = ScriptedCell(SCENE, script=[2])  # the grasp lifts the shaft, a neighbour

    def capture(xy):
        hm = np.zeros((n, n), np.float32)
        hm[n // 2 + 5:n // 2 + 9, n // 2 - 2:n // 2 + 2] = 0.02  # 10-16 mm from the centre
        return hm

    cell.capture = capture
    cell.look = lambda: [Detection(i, c, xy, 100, 1e-3, 0.0) for i, (c, xy) in cell.objects.items() if i != 1]
    p = planner(cell)
    first = p.tracker.update([Detection(i, c, xy, 100, 1e-3, 0.0) for i, (c, xy) in cell.objects.items()])
    _fixed_grasps(p, (n // 2 + 6, n // 2))  # on the neighbour, inside the centre window
    report = p.pursue(next(d for d in first if d.class_name == "spring"))
    assert not report.success and report.placed_neighbours == 1


def test_a_target_neither_camera_sees_ends_the_attempt():
    cell = ScriptedCell(SCENE, script=[])
    p = planner(cell)
    (target,) = [d for d in p.look() if d.class_name == "spring"]
    cell.objects.pop(1)  # gone (knocked out of reach) without a grasp
    report = p.pursue(target)
    assert not report.success and "disagree" in report.ended


def test_for_a_class_target_another_object_of_the_class_stands_in_for_a_lost_one():
    scene = [("spring", (0.0, 0.01)), ("spring", (0.2, 0.0)), ("cap", (0.1, 0.1))]
    n = CFG.heightmap.pixels
    for target, stands_in in (({"target_class": "spring"}, True), ({"target_id": 0}, False)):
        cell = ScriptedCell(scene, script=[1])
        p = planner(cell)
        look = cell.look

        def look_once():  # perception sees the first spring once; then it has been knocked out of the cell
            detections = look()
            cell.objects.pop(0, None)
            return detections

        cell.look = look_once
        _fixed_grasps(p, (n // 2, n // 2))
        (report,) = p.run(**target)
        assert report.target_id == 0
        assert report.success is stands_in and cell.placed == ([1] if stands_in else [])


def test_for_a_class_target_a_neighbour_of_another_class_held_from_on_top_is_not_counted():
    # The shaft lies on the spring; the grasp takes the shaft and knocks the spring 20 cm away, past
    # the tracker's reach: the spring's id is gone and the wrist camera sees nothing at its place, as
    # after a success, but perception still counts one spring.
    cell = ScriptedCell([("spring", (0.0, 0.0)), ("shaft", (0.0, 0.0))], script=[1, 0])

    def knock_the_spring_away(cell):
        if cell.held == 1:
            cell.objects[0] = ("spring", (0.2, 0.0))

    report = _class_target_run(cell, "spring", knock_the_spring_away)
    # The shaft was set aside, then the spring, followed to where it went, was taken.
    assert report.success and report.placed_neighbours == 1 and cell.placed == [1, 0]


def test_for_a_class_target_taking_the_one_pursued_counts_where_the_counts_say_nothing():
    # Blocks: the grasp takes the pursued "7" while perception renames a "3" far off as a "4", so two
    # classes' counts fall by one and the counts cannot tell which was taken; then the planner asks
    # whether it took the one pursued: gone from perception, and from the wrist camera's view of its place.
    cell = ScriptedCell([("7", (0.0, 0.0)), ("3", (0.2, 0.0))], script=[0])

    def rename_the_3(cell):
        cell.objects[1] = ("4", (0.2, 0.0))

    report = _class_target_run(cell, "7", rename_the_3)
    assert report.success and report.actions == 1 and cell.placed == [0]


def test_the_class_a_grasp_took_is_the_one_whose_count_fell_most():
    from stablegrasp.task.planner import took_one_of

    def look(*classes):
        return [Detection(i, c, (0.01 * i, 0.0), 100, 1e-3, 0.0) for i, c in enumerate(classes)]

    before = look("molar", "molar", "molar", "premolar", "premolar")
    assert took_one_of(before, look("molar", "molar", "premolar", "premolar"), "molar")
    assert not took_one_of(before, look("molar", "molar", "premolar", "premolar"), "premolar")
    # One premolar fewer and as many molars: a premolar was taken.
    assert took_one_of(before, look("molar", "molar", "molar", "premolar"), "premolar")
    # Both fell by one: the counts cannot say which was taken.
    tie = look("molar", "molar", "premolar")
    assert took_one_of(before, tie, "molar") is None and took_one_of(before, tie, "premolar") is None
    assert took_one_of(before, tie, "incisor") is False


def test_a_target_out_of_the_cells_reach_ends_its_attempt_not_the_task():
    from stablegrasp.geometry.heightmap import SurfaceBounds

    cell = ScriptedCell(SCENE, script=[])
    cell.surface_bounds = SurfaceBounds((0.5, 0.6), (0.5, 0.6))  # a bin far from every object: no action fits
    reports = planner(cell).run(target_class="spring")
    assert [r.success for r in reports] == [False] and reports[0].actions == 0
    assert reports[0].ended.startswith("out of the cell's reach: no action is feasible")
