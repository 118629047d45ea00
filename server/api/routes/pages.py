"""The landing page (``static/index.html``); the rest of static/ is mounted at /static."""

from fastapi import APIRouter
from fastapi.responses import FileResponse

from server.deps import SettingsDep

router = APIRouter(include_in_schema=False)


@router.get("/")
def index(settings: SettingsDep) -> FileResponse:
    return FileResponse(settings.static_dir / "index.html", media_type="text/html")
