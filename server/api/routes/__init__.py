"""Thin route modules: parse the request, call the planner or the runtime, build the response."""

from fastapi import APIRouter

from server.api.routes import feed, health, obstacles, pages, planning, robot, scenarios, stream, tasks

api_router = APIRouter()  # each route lists the errors it can return (schemas.error_responses)
for module in (pages, health, robot, obstacles, planning, tasks, scenarios, feed, stream):
    api_router.include_router(module.router)
