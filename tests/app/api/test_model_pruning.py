"""Pruning old model versions' artifacts (`irmkg models prune`): every version but the newest N and the
active one loses its artifact and keeps its row; a pruned version can be neither activated nor loaded, and
the service answers on as before. Without --yes nothing changes."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select
from typer.testing import CliRunner

from app.cli import cli
from app.db.models import ModelVersion
from app.errors import IrmkgError
from app.models import registry


def prune(*args: str) -> str:
    """`irmkg models prune …`, in this process (the CLI as typed, without loading torch again per call)."""
    done = CliRunner().invoke(cli, ["models", "prune", *args])
    assert done.exit_code == 0, done.output
    return " ".join(done.output.split())


def artifact_sizes(db) -> dict[int, int]:
    with db.read() as session:
        return dict(session.execute(select(ModelVersion.version, func.length(ModelVersion.artifact))).all())


def test_pruning_keeps_the_newest_and_the_active_version_and_refuses_to_bring_back_a_pruned_one(api):
    db, schema, admin = api.app.state.db, api.app.state.schema, api.key("admin")
    state = registry.load(db, 1, schema)
    for _ in range(3):
        registry.save_version(db, state, parent=1, session_id=None)  # versions 2, 3, 4
    assert api.post("/v1/models/2/activate", headers=admin).status_code == 200
    before = artifact_sizes(db)
    assert all(size > 100_000 for size in before.values()), before

    said = prune("--keep", "1")
    assert said.startswith("would prune the artifacts of versions 1, 3 (") and "versions 2, 4 would keep theirs" in said
    assert artifact_sizes(db) == before  # a dry run

    said = prune("--keep", "1", "--yes")
    assert said.startswith(f"pruned the artifacts of versions 1, 3 ({(before[1] + before[3]) / 1e6:.1f} MB)"), said
    assert "versions 2, 4 keep their artifacts" in said
    assert artifact_sizes(db) == {1: 0, 2: before[2], 3: 0, 4: before[4]}
    listed = {m["version"]: m for m in api.get("/v1/models", headers=admin).json()["items"]}
    assert [v for v, m in sorted(listed.items()) if m["artifact_pruned_at"]] == [1, 3]
    assert listed[1]["metrics"] and listed[1]["artifact_sha256"]  # the row stays
    assert api.post("/dashboard/login", data={"api_key": api.tokens["client"]}, follow_redirects=False).status_code == 303
    page = api.get("/dashboard/learning").text
    assert page.count("(artifact pruned)") == 2 and 'data-version="3"' in page

    for force in ("false", "true"):
        r = api.post("/v1/models/3/activate", params={"force": force}, headers=admin)
        assert r.status_code == 409 and r.json()["code"] == "model_not_activatable", r.text
        assert "model version 3's artifact was pruned on" in r.json()["detail"]
    with pytest.raises(IrmkgError, match="cannot be loaded"):
        registry.load(db, 1, schema)
    assert registry.active_version(db) == 2
    answer = api.post("/v1/predictions", json={"task_instance": "Lift_Plier_1"}, headers=api.key("client"))
    assert answer.status_code == 200 and answer.json()["model_version"] == 2

    assert api.post("/v1/models/4/activate", headers=admin).status_code == 200
    assert prune("--keep", "1", "--yes").startswith("pruned the artifacts of version 2 (")
    assert prune("--keep", "2", "--yes") == "nothing to prune: version 4 keeps its artifact"


def test_keep_must_be_at_least_one(api):
    done = CliRunner().invoke(cli, ["models", "prune", "--keep", "0", "--yes"])
    assert done.exit_code == 2 and "--keep" in done.output
    assert all(artifact_sizes(api.app.state.db).values())
