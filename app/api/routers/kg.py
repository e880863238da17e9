"""The knowledge graph: schema, entities, triples, export."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, Field

from app.api.deps import ClientKey, DbDep, SchemaDep
from app.api.problems import ApiError
from app.errors import did_you_mean, shown
from app.kg import service as kg_service
from app.kg.queries import entity_detail, list_entities, list_triples, names_of_type

router = APIRouter(prefix="/v1", tags=["knowledge graph"])


class EntityTypeOut(BaseModel):
    name: str
    description: str
    members: list[str] | None = Field(description="The allowed names of a closed type; null for open types.")


class RelationOut(BaseModel):
    name: str
    domain: str
    range: str
    parameter: bool = Field(description="A relation a robot asks about (Which_Gripper, Which_Force, Which_Component).")
    description: str


class SetpointOut(BaseModel):
    unit: str
    levels: dict[str, float]


class SchemaOut(BaseModel):
    name: str
    version: int
    entity_types: list[EntityTypeOut]
    relations: list[RelationOut]
    setpoints: dict[str, SetpointOut]


@router.get("/schema", response_model=SchemaOut, summary="The graph's schema")
def get_schema(schema: SchemaDep, _: ClientKey):
    """Entity types (with the closed vocabularies: materials, component and task categories, grippers,
    force levels), relations with their domain and range, and the force setpoints per gripper."""
    return SchemaOut(
        name=schema.name, version=schema.version,
        entity_types=[EntityTypeOut(name=t.name, description=t.description, members=list(t.members) if t.members else None)
                      for t in schema.entity_types.values()],
        relations=[RelationOut(name=r.name, domain=r.domain, range=r.range, parameter=r.parameter, description=r.description)
                   for r in schema.relations.values()],
        setpoints={k: SetpointOut(unit=v.unit, levels=v.levels) for k, v in schema.setpoints.items()},
    )


class EntityOut(BaseModel):
    name: str
    type: str
    session_id: int


class EntityPage(BaseModel):
    items: list[EntityOut]
    total: int


class TripleOut(BaseModel):
    head: str
    relation: str
    tail: str
    session_id: int


class TriplePage(BaseModel):
    items: list[TripleOut]
    total: int


class EntityDetail(EntityOut):
    outgoing: list[TripleOut]
    incoming: list[TripleOut]


Offset = Annotated[int, Query(ge=0)]
Limit = Annotated[int, Query(ge=1, le=1000)]


@router.get("/entities", response_model=EntityPage, summary="List entities")
def get_entities(db: DbDep, schema: SchemaDep, _: ClientKey, type: str | None = None,
                 prefix: Annotated[str | None, Query(max_length=200)] = None, offset: Offset = 0, limit: Limit = 100):
    """Entities, optionally of one `type` and whose name starts with `prefix`; paginated (`items`, `total`).
    The prefix is case-sensitive, as names are everywhere (`/v1/entities/{name}`, `/v1/triples`, `/v1/links`):
    `Plier` and `plier` would be two entities."""
    if type is not None and type not in schema.entity_types:
        raise ApiError(422, "invalid_request", f"unknown entity type {shown(type)}", details=[f"known: {', '.join(schema.entity_types)}"])
    items, total = list_entities(db, type_name=type, prefix=prefix, offset=offset, limit=limit)
    return EntityPage(items=[EntityOut(**i) for i in items], total=total)


@router.get("/entities/{name}", response_model=EntityDetail, summary="One entity with its triples")
def get_entity(name: str, db: DbDep, _: ClientKey):
    """An entity with its outgoing and incoming triples."""
    detail = entity_detail(db, name)
    if detail is None:
        hint = did_you_mean(name, names_of_type(db))
        raise ApiError(404, "unknown_entity", f"unknown entity {shown(name)}" + (f" ({hint})" if hint else ""))
    return EntityDetail(**detail)


@router.get("/triples", response_model=TriplePage, summary="List triples")
def get_triples(db: DbDep, schema: SchemaDep, _: ClientKey, head: str | None = None, relation: str | None = None,
                tail: str | None = None, session_id: int | None = None, offset: Offset = 0, limit: Limit = 100):
    """Triples filtered by head, relation, tail and the learning session that added them; paginated. A
    relation the schema lacks is 422, naming the one meant (`which_gripper`: did you mean Which_Gripper?),
    rather than an empty page."""
    if relation is not None:
        schema.relation(relation, shown(relation))
    items, total = list_triples(db, head=head, relation=relation, tail=tail, session_id=session_id, offset=offset, limit=limit)
    return TriplePage(items=[TripleOut(**i) for i in items], total=total)


@router.get("/kg/export", summary="Export the whole graph", response_class=StreamingResponse,
            responses={200: {"content": {"text/tab-separated-values": {}, "application/x-ndjson": {}}}})
def export(db: DbDep, _: ClientKey, format: Literal["tsv", "jsonl"] = "tsv"):
    """Every triple, streamed: TSV (`head relation tail`, re-importable as an upload) or JSON lines with
    entity types and provenance."""
    media = "text/tab-separated-values" if format == "tsv" else "application/x-ndjson"
    return StreamingResponse(kg_service.export_lines(db, format), media_type=media,
                             headers={"Content-Disposition": f'attachment; filename="irmkg.{format}"'})
