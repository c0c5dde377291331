"""Task objects, in the manner of pink and placo: each has a priority (lower first) and
targets set in code; a `TaskStack` of them drives the Controller tick by tick."""

from wbqp.tasks.balance import BodyOrientationTask, ComTask
from wbqp.tasks.limb import ContactTask, FrameTask, JointHoldTask
from wbqp.tasks.posture import PostureTask
from wbqp.tasks.stack import TaskStack
from wbqp.tasks.task import Task

__all__ = [
    "BodyOrientationTask",
    "ComTask",
    "ContactTask",
    "FrameTask",
    "JointHoldTask",
    "PostureTask",
    "Task",
    "TaskStack",
]
