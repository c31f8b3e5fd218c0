"""How a lid or cap on its container's mouth is moved: the planned path, and what the
simulated station does with it.

For each scenario's script, every manipulation of a lid on its container (unscrew, screw,
lift, insert, open, close):

- planned (``autonomy.execute.dry_run``, no simulation): how far the held lid's centre
  leaves the straight line between its path's ends (for a twist on the seat: its axis), and
  how far its axis tilts, sampled every 5 ms of the trajectory, not only at the IK points;
- simulated (the station, the script played as ``gaze-autonomy execute`` plays it): how far
  the container, standing free on the table, turned (yaw) and slid during that primitive,
  the lid's largest tilt and the arm's largest joint tracking error.

    python docs/studies/seated_twist/measure.py [--scenarios cleaning_sponge] [--no-sim] \
        [--out FILE.json]

It uses only the package's public functions, so the same file runs against an older checkout
(``PYTHONPATH=OLD``) for a before/after comparison.
"""

import argparse
import json

import numpy as np

SEATED = ("unscrew", "screw", "lift", "insert", "open", "close")
SCENARIOS = ("cleaning_sponge", "powdered_drink", "instant_coffee")



def planned(name):
    """[(primitive, duration_s, off_line_mm, tilt_deg)] for the seated lid motions."""
    from gaze_autonomy.autonomy.commands import scenario_intent
    from gaze_autonomy.autonomy.execute import dry_run
    from gaze_autonomy.autonomy.primitives import planned_outcome
    from gaze_autonomy.autonomy.world import PlanningWorld

    scenario, steps = scenario_intent(name)
    world = PlanningWorld(scenario).build_scenes()
    snapshot, rows = world.initial_snapshot(), []
    for dry in dry_run(scenario, steps):
        plan = dry.result
        if dry.step.verb == "manipulate" and plan.subverb in SEATED:
            scene = world.scene(plan.held)
            scene.set_snapshot(snapshot)
            trajectory = plan.stages[0].trajectory
            _, q, _, _ = trajectory.sample(0.005)
            X = np.array([scene.X_WO(plan.held, qk) for qk in q])
            w = X[:, :3, 3] - X[0, :3, 3]
            line = X[-1, :3, 3] - X[0, :3, 3]
            if np.linalg.norm(line) > 1e-6:
                u = line / np.linalg.norm(line)
                w = w - np.outer(w @ u, u)
            tilt = np.arccos(np.clip(X[:, :3, 2] @ X[0, :3, 2], -1.0, 1.0))
            rows.append({"primitive": f"{plan.subverb} {plan.held}",
                         "duration_s": round(float(trajectory.duration), 2),
                         "off_line_mm": round(float(np.linalg.norm(w, axis=1).max() * 1e3), 3),
                         "tilt_deg": round(float(np.rad2deg(tilt.max())), 3)})
        snapshot = planned_outcome(world, snapshot, plan)
    return rows


def simulated(name):
    """[(primitive, outcome, container yaw change deg, slide mm, lid tilt deg, joint error
    rad)] for the seated lid motions of the script played in the station."""
    from gaze_autonomy.autonomy import execute as ex
    from gaze_autonomy.autonomy.commands import scenario_intent
    from gaze_autonomy.scene.station import make_simulator

    scenario, steps = scenario_intent(name)
    diagram, _, executor, handles = ex.build_execute_diagram(scenario)
    simulator = make_simulator(diagram, handles)
    context = simulator.get_mutable_context()
    ex.set_intent(diagram, context, None)
    simulator.Initialize()
    plant = handles.plant
    plant_context = plant.GetMyContextFromRoot(context)
    executor_context = diagram.GetSubsystemContext(executor, context)
    records = diagram.GetOutputPort("executor.records")

    def pose(obj):
        return plant.EvalBodyPoseInWorld(plant_context, handles.object_body(obj)).GetAsMatrix4()

    def yaw(X):
        return np.rad2deg(np.arctan2(X[1, 0], X[0, 0]))

    rows, held = [], ""
    for step in steps:
        gaze = ex.set_down_gaze_point(scenario, held) if step.verb == "set_down" and held else None
        ex.set_intent(diagram, context, step, gaze)
        seated = step.verb == "manipulate" and step.subverb in SEATED
        X0 = pose(step.target) if seated else None
        lid = held
        tilt, error = 0.0, 0.0
        count, t_end = len(records.Eval(context)), context.get_time() + ex.STEP_TIMEOUT_S
        while len(records.Eval(context)) == count and context.get_time() < t_end:
            simulator.AdvanceTo(context.get_time() + ex.CHUNK_S)
            if seated:
                q = plant.GetPositions(plant_context, handles.arm_instance)
                q_cmd = executor.GetOutputPort("arm_desired_state").Eval(executor_context)[:7]
                error = max(error, float(np.max(np.abs(q - q_cmd))))
                tilt = max(tilt, float(np.rad2deg(np.arccos(np.clip(pose(lid)[2, 2], -1, 1)))))
        ex.set_intent(diagram, context, None)
        simulator.AdvanceTo(context.get_time() + ex.GAP_S)
        done = list(records.Eval(context))
        if len(done) == count:
            break
        last = done[-1]
        if seated:
            X1 = pose(step.target)
            rows.append({"primitive": f"{step.subverb} {lid}", "outcome": last.outcome,
                         "post_condition_met": bool(last.post_condition_met),
                         "container_yaw_deg": round(float(yaw(X1) - yaw(X0)), 2),
                         "container_slide_mm": round(float(np.linalg.norm(
                             X1[:2, 3] - X0[:2, 3]) * 1e3), 2),
                         "lid_tilt_deg": round(tilt, 2), "joint_error_rad": round(error, 4)})
        held = ex._held_after(step, last, held)
        if not (last.outcome == "done" and last.post_condition_met):
            break
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", default=",".join(SCENARIOS))
    parser.add_argument("--no-sim", action="store_true", help="the planned paths only")
    parser.add_argument("--out", help="JSON file for the rows (written atomically)")
    args = parser.parse_args()
    out = {}
    for name in args.scenarios.split(","):
        out[name] = {"planned": planned(name)}
        print(f"\n{name}: planned\n| primitive | s | off line mm | tilt ° |\n|---|---|---|---|")
        for r in out[name]["planned"]:
            print(f"| {r['primitive']} | {r['duration_s']} | {r['off_line_mm']} | "
                  f"{r['tilt_deg']} |")
        if not args.no_sim:
            out[name]["simulated"] = simulated(name)
            print(f"\n{name}: simulated\n| primitive | outcome | container yaw ° | slide mm | "
                  "lid tilt ° | joint error rad |\n|---|---|---|---|---|---|")
            for r in out[name]["simulated"]:
                print(f"| {r['primitive']} | {r['outcome']} | {r['container_yaw_deg']} | "
                      f"{r['container_slide_mm']} | {r['lid_tilt_deg']} | "
                      f"{r['joint_error_rad']} |")
    if args.out:
        from gaze_autonomy.io_atomic import write_text_atomic

        write_text_atomic(args.out, json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
