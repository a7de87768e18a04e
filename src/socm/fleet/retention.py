"""How much of its history a fleet holds in memory.

A long-running fleet need not hold every task it has seen: with
``keep_finished`` it holds at most that many ended tasks (the first ended leave
first), and a task that left is read back with ``load_task(task_id)`` (the
service reads its events from the database). Open tasks are always held. Given
``find_request`` (request id -> task id or ``None``), the request id of a task
that left is forgotten too, and looked up that way when a client retries
late; without it, request ids are all held.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from .state import TaskState

__all__ = ["Retention"]


class Retention:
    def __init__(self, keep_finished: int | None = None,
                 load_task: Callable[[str], TaskState] | None = None,
                 find_request: Callable[[str], str | None] | None = None):
        self.keep_finished = keep_finished
        self.load_task = load_task
        self.find_request = find_request
        self.forgot_requests = False  # has a request id left memory (ask find_request)?
        self.finished: deque[str] = deque()  # ended tasks held, the first ended first

    def retire(self, task_id: str, tasks: dict[str, TaskState],
               by_request: dict[str, str]) -> None:
        """An ended task; past ``keep_finished`` ended tasks, the first ended leaves
        ``tasks`` (and its request id ``by_request``, when ``find_request`` finds it)."""
        if self.keep_finished is None:
            return
        self.finished.append(task_id)
        while len(self.finished) > self.keep_finished:
            gone = tasks.pop(self.finished.popleft())
            if self.find_request is not None and gone.request_id is not None:
                del by_request[gone.request_id]  # find_request finds it from now on
                self.forgot_requests = True

    def request(self, request_id: str, by_request: dict[str, str]) -> str | None:
        """The task of ``request_id``, held or not."""
        known = by_request.get(request_id)
        if known is None and self.forgot_requests and self.find_request is not None:
            known = self.find_request(request_id)
        return known

    def load(self, task_id: str, held: dict[str, TaskState], last_number: int
             ) -> TaskState | None:
        """A task of this fleet no longer held, read back (``None``: no such task)."""
        if self.load_task is None or task_id in held:
            return None
        number = task_id.removeprefix("task-")  # the fleet's ids are task-<number>
        if number.isdecimal() and number == str(int(number)) and 0 < int(number) <= last_number:
            return self.load_task(task_id)
        return None
