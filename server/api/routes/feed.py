from fastapi import APIRouter, WebSocket

from server.deps import SettingsDep, WebSocketGuard, WorldDep
from server.live.ingest import run_feed

router = APIRouter()


@router.websocket("/ws/obstacles", dependencies=[WebSocketGuard])
async def obstacle_feed(ws: WebSocket, world: WorldDep, settings: SettingsDep) -> None:
    """The live obstacle feed; protocol in :mod:`server.live.ingest`."""
    await ws.accept()
    await run_feed(ws, world, max_frame_bytes=settings.ws_max_frame_bytes)
