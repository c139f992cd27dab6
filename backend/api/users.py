from __future__ import annotations

from fastapi import APIRouter, status

from backend.api.deps import AdminUser, SessionDep
from backend.db.repositories.users import UserRepository
from backend.schemas.common import ErrorBody
from backend.schemas.users import UserCreate, UserOut
from backend.services import users as user_service

router = APIRouter(tags=["users"])


@router.get("/users", response_model=list[UserOut])
def list_users(session: SessionDep, _admin: AdminUser) -> list[UserOut]:
    return [UserOut.model_validate(u) for u in UserRepository(session).list()]


@router.post(
    "/users",
    response_model=UserOut,
    status_code=status.HTTP_201_CREATED,
    responses={409: {"model": ErrorBody}, 403: {"model": ErrorBody}},
)
def create_user(body: UserCreate, session: SessionDep, admin: AdminUser) -> UserOut:
    user = user_service.create_user(
        session,
        email=str(body.email),
        password=body.password,
        role=body.role,
        full_name=body.full_name,
        actor_id=admin.id,
    )
    return UserOut.model_validate(user)
