"""Online tasks on the arm: ``POST /tasks`` starts one, ``GET /tasks/{id}`` shows it, ``DELETE`` stops it."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from server.api.schemas import TaskCreate, TaskPublic, error_responses
from server.deps import Authorized, TasksDep

router = APIRouter(prefix="/tasks", tags=["tasks"])


@router.post(
    "",
    dependencies=[Authorized],
    status_code=status.HTTP_201_CREATED,
    responses=error_responses(401, 403, 409, 413, 422, 503),
)
def start_task(body: TaskCreate, tasks: TasksDep, response: Response) -> TaskPublic:
    """Start executing: the control loop steps the hybrid planner against the live world at the control rate.

    409 while another task is active, when the start configuration is closer than the safety
    distance to an obstacle, or when no path exists now; 422 for a goal out of the grid, inside
    an inflated obstacle or out of reach. The safety distance defaults to the viewer's slider.
    """
    task = tasks.start(
        body.goal,
        body.q_start,
        safety_distance=body.safety_distance,
        max_joint_speed=body.max_joint_speed,
        max_tool_speed=body.max_tool_speed,
        mode=body.mode,
    )
    response.headers["Location"] = f"/tasks/{task.id}"
    return TaskPublic(**task.public())


@router.get("", responses=error_responses(503))
def list_tasks(tasks: TasksDep) -> list[TaskPublic]:
    """The most recent tasks, oldest first (the last one may be active)."""
    return [TaskPublic(**t.public()) for t in tasks.list()]


@router.get("/{task_id}", responses=error_responses(404, 503))
def get_task(task_id: str, tasks: TasksDep) -> TaskPublic:
    """State, progress, timings and events of a task; 404 for an unknown id."""
    return TaskPublic(**tasks.get(task_id).public())


@router.delete("/{task_id}", dependencies=[Authorized], responses=error_responses(401, 403, 404, 503))
def stop_task(task_id: str, tasks: TasksDep) -> TaskPublic:
    """Stop a task: the arm halts and holds where it is. An ended task is returned unchanged."""
    return TaskPublic(**tasks.stop(task_id).public())
