"""Prepared specimens and layers, shared by the cases that start from them."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, HTTPException, Path

from storage import specimens as specimen_store

from ..deps import SessionDep, require_read
from ..schemas import ErrorBody

router = APIRouter(prefix="/api/specimens", tags=["specimens"], dependencies=[Depends(require_read)])


@router.get("/{specimen_id}", responses={404: {"model": ErrorBody}})
def specimen(session: SessionDep,
             specimen_id: str = Path(..., pattern=r"^[A-Za-z0-9]{1,64}$")) -> dict[str, Any]:
    """A prepared specimen (or layer): its state, preparation parameters and record."""
    row = specimen_store.get_specimen(session=session, specimen_id=specimen_id)
    if row is None:
        raise HTTPException(404, f"no specimen {specimen_id}")
    return {"id": row.id, "kind": row.kind, "state": row.state, "params": row.params, "info": row.info,
            "reason": row.reason, "worker": row.worker, "checksum": row.checksum,
            "created_at": row.created_at.isoformat() if row.created_at else None}
