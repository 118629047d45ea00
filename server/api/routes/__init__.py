"""Thin route modules: parse the request, call the planner or the runtime, build the response."""

from fastapi import APIRouter

from server.api.routes import feed, health, obstacles, pages, planning, robot, scenarios, stream, tasks
from server.api.schemas.common import ERROR_RESPONSES

api_router = APIRouter(responses=ERROR_RESPONSES)
for module in (pages, health, robot, obstacles, planning, tasks, scenarios, feed, stream):
    api_router.include_router(module.router)
