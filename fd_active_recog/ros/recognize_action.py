"""The typed `~/recognize_episode` action (fd_active_recog_interfaces/action/Recognize), served
beside the `~/recognize` Trigger service where the interface package is installed.

The interface package is an ament_cmake package of its own (interfaces/ in the source tree):
an ament_python package cannot generate message types. Where it is not built and sourced, the
node serves the Trigger service alone and says so once at start. A goal runs the same episode
as a Trigger call: feedback after every view, cancel at any wait (the episode stops where it
is), and a typed result that also carries the Trigger's JSON answer.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from typing import Any

ACTION_NAME = "~/recognize_episode"
PENDING_S = 5.0  # how long an accepted goal may wait for its execution before it stops blocking others


def recognize_action_type() -> Any | None:
    """The Recognize action type, or None where fd_active_recog_interfaces is not installed."""
    try:
        from fd_active_recog_interfaces.action import Recognize
    except ImportError:
        return None
    return Recognize


class RecognizeActionServer:
    """Serves `~/recognize_episode` with a node's episode runner.

    `run_episode(on_step, cancelled)` runs one episode and returns the Trigger's JSON document;
    it calls `on_step(step)` after each view and stops with an error once `cancelled()` is true.
    `try_begin()` / `end()` take and give back the node's one-episode-at-a-time lock, `busy()`
    says whether it is taken, `wake()` wakes the episode's waits (to see a cancel at once), and
    `pose_stamped(doc)` is the answer's object pose as a PoseStamped.
    """

    def __init__(self, node, action_type, run_episode: Callable, try_begin: Callable[[], bool],
                 end: Callable[[], None], busy: Callable[[], bool], wake: Callable[[], None],
                 pose_stamped: Callable, callback_group=None) -> None:
        from rclpy.action import ActionServer, CancelResponse, GoalResponse

        self.node, self.action, self.run_episode = node, action_type, run_episode
        self.try_begin, self.end, self.busy, self.wake = try_begin, end, busy, wake
        self.pose_stamped = pose_stamped
        self._pending_lock = threading.Lock()
        self._pending_until = 0.0  # steady clock: an accepted goal not yet executed holds its place until then
        self._cancel = CancelResponse.ACCEPT
        self._accept, self._reject = GoalResponse.ACCEPT, GoalResponse.REJECT
        self.server = ActionServer(node, action_type, ACTION_NAME, self._execute, goal_callback=self._on_goal,
                                   cancel_callback=self._on_cancel, callback_group=callback_group)

    def _on_goal(self, _goal) -> Any:
        # One episode at a time, whichever interface asked for it: a goal during one is refused.
        # The lock itself is taken in _execute: rclpy may accept a goal and never execute it
        # (its client gone before the response), and a lock taken here would then stay taken.
        # Until then the accepted goal is pending, for at most PENDING_S, so that a second goal
        # sent right after the first is refused too rather than accepted and then aborted. (A
        # Trigger call in that window still wins the lock, and the goal is then aborted.)
        with self._pending_lock:
            if self.busy() or time.monotonic() < self._pending_until:
                self.node.get_logger().warn("recognize_episode goal refused: an episode is already running")
                return self._reject
            self._pending_until = time.monotonic() + PENDING_S
        return self._accept

    def _on_cancel(self, _goal_handle) -> Any:
        self.wake()
        return self._cancel

    def _execute(self, goal_handle) -> Any:
        Result, Feedback = self.action.Result, self.action.Feedback
        began = self.try_begin()
        with self._pending_lock:  # after the lock is taken: no moment with neither
            self._pending_until = 0.0
        if not began:  # a Trigger call began an episode after the goal was accepted
            goal_handle.abort()
            return Result(success=False, json=json.dumps({"success": False, "error": "an episode is already "
                                                          "running; wait for its answer"}))
        try:
            def on_step(step) -> None:
                best = step.classes[0] if step.classes else None
                goal_handle.publish_feedback(Feedback(
                    step=int(step.index), best_object=best["object"] if best else "",
                    best_cost=float(best["cost"]) if best else 0.0, hypotheses=len(step.hypotheses)))

            doc = self.run_episode(on_step, lambda: goal_handle.is_cancel_requested)
        finally:
            self.end()
        result = Result(success=bool(doc.get("success")), object=doc.get("object") or "",
                        score=float(doc.get("score") or 0.0), stop_reason=str(doc.get("stop_reason") or ""),
                        views=len(doc.get("views", [])), json=json.dumps(doc))
        if doc.get("object_pose") is not None:
            result.object_pose = self.pose_stamped(doc)
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif result.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result
