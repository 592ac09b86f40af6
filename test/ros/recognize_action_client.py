"""Sends goals to the recognizer's ~/recognize_episode action and prints what came back, as JSON.

Run in a process of its own, with the interface package on PYTHONPATH and LD_LIBRARY_PATH (as a
sourced workspace has them): `python recognize_action_client.py run|cancel|two`.
"""

import json
import sys
import time

import rclpy
from action_msgs.msg import GoalStatus
from fd_active_recog_interfaces.action import Recognize
from rclpy.action import ActionClient


def main() -> None:
    mode = sys.argv[1]
    rclpy.init()
    node = rclpy.create_node("recognize_action_client")
    client = ActionClient(node, Recognize, "/recognizer/recognize_episode")
    out: dict = {"server": client.wait_for_server(timeout_sec=20), "feedback": []}

    def spin_until(future, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)

    goal = client.send_goal_async(Recognize.Goal(), feedback_callback=lambda m: out["feedback"].append(
        {"step": m.feedback.step, "best_object": m.feedback.best_object, "hypotheses": m.feedback.hypotheses}))
    spin_until(goal, 20)
    handle = goal.result()
    out["accepted"] = bool(handle and handle.accepted)
    if mode == "two":  # a second goal while the first runs is refused
        second = client.send_goal_async(Recognize.Goal())
        spin_until(second, 20)
        out["second_accepted"] = bool(second.result() and second.result().accepted)
    if mode == "cancel":
        deadline = time.monotonic() + 30
        while not out["feedback"] and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        cancel = handle.cancel_goal_async()
        spin_until(cancel, 20)
    result = handle.get_result_async()
    spin_until(result, 90)
    r = result.result()
    out["status"] = {GoalStatus.STATUS_SUCCEEDED: "succeeded", GoalStatus.STATUS_ABORTED: "aborted",
                     GoalStatus.STATUS_CANCELED: "canceled"}.get(r.status, str(r.status))
    res = r.result
    out["result"] = {"success": res.success, "object": res.object, "views": res.views,
                     "stop_reason": res.stop_reason, "frame_id": res.object_pose.header.frame_id,
                     "position": [res.object_pose.pose.position.x, res.object_pose.pose.position.y,
                                  res.object_pose.pose.position.z], "json": json.loads(res.json)}
    print(json.dumps(out))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
