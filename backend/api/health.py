from __future__ import annotations

from fastapi import APIRouter, Request
from pydantic import BaseModel
from sqlalchemy import text

from backend import __version__
from backend.api.deps import SessionDep

router = APIRouter(tags=["health"])


class Health(BaseModel):
    status: str
    database: str
    version: str


@router.get("/health", response_model=Health)
def health(session: SessionDep, request: Request) -> Health:
    session.execute(text("SELECT 1"))
    return Health(status="ok", database=request.app.state.engine.dialect.name, version=__version__)
