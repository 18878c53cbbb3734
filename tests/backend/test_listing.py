"""Recording list: pagination, sort, filters; PATCH; DELETE removes unreferenced blobs only."""

from __future__ import annotations

from pathlib import Path

from backend_testutil import folder_files
from fastapi.testclient import TestClient

from backend.config import Settings
from backend.storage import get_store, keys


def _upload(client: TestClient, sim_dir: Path, i: int, name: str, tags: str) -> dict:
    files = folder_files(sim_dir) + [("files", ("notes.txt", f"variant {i}".encode()))]
    r = client.post("/api/v1/recordings", files=files, data={"name": name, "tags": tags})
    assert r.status_code == 201, r.text
    return r.json()


def test_pagination_sort_filter(client: TestClient, settings: Settings, sim_dir: Path) -> None:
    names = ["delta", "alpha", "Charlie", "bravo", "echo"]
    recs = [_upload(client, sim_dir, i, n, "even" if i % 2 == 0 else "odd")
            for i, n in enumerate(names)]
    page = client.get("/api/v1/recordings?limit=2&offset=0").json()
    assert page["total"] == 5 and page["limit"] == 2 and len(page["items"]) == 2
    assert [x["id"] for x in page["items"]] == [recs[4]["id"], recs[3]["id"]]  # newest first
    seen = []
    for off in range(0, 5, 2):
        seen += [x["id"] for x in client.get(f"/api/v1/recordings?limit=2&offset={off}")
                 .json()["items"]]
    assert sorted(seen) == sorted(r["id"] for r in recs) and len(set(seen)) == 5
    by_name = client.get("/api/v1/recordings?sort=name").json()["items"]
    assert [x["name"] for x in by_name] == sorted(names)
    asc = client.get("/api/v1/recordings?sort=created_at").json()["items"]
    assert [x["id"] for x in asc] == [r["id"] for r in recs]
    q = client.get("/api/v1/recordings?q=HAR").json()
    assert q["total"] == 1 and q["items"][0]["name"] == "Charlie"
    odd = client.get("/api/v1/recordings?tag=odd").json()
    assert odd["total"] == 2 and {x["name"] for x in odd["items"]} == {"alpha", "bravo"}
    assert client.get("/api/v1/recordings?status=ready").json()["total"] == 0
    assert client.get("/api/v1/recordings?status=pending").json()["total"] == 5
    assert client.get("/api/v1/recordings?sort=-duration").status_code == 200

    # PATCH
    r = client.patch(f"/api/v1/recordings/{recs[0]['id']}", json={"name": "zulu",
                                                                  "tags": ["x", " y ", "x"]})
    assert r.status_code == 200 and r.json()["name"] == "zulu" and r.json()["tags"] == ["x", "y"]
    assert client.patch(f"/api/v1/recordings/{recs[0]['id']}",
                        json={"colour": "red"}).status_code == 422

    # DELETE: shared blobs stay while another recording references them
    shared = next(f["sha256"] for f in recs[0]["files"] if f["name"] == "run.json")
    own = next(f["sha256"] for f in recs[0]["files"] if f["name"] == "notes.txt")
    assert client.delete(f"/api/v1/recordings/{recs[0]['id']}").status_code == 204
    assert client.get(f"/api/v1/recordings/{recs[0]['id']}").status_code == 404
    store = get_store(settings)
    assert store.exists(keys.blob(shared))
    assert not store.exists(keys.blob(own))
    for r in recs[1:]:
        assert client.delete(f"/api/v1/recordings/{r['id']}").status_code == 204
    assert list(store.iter_objects(keys.BLOBS + "/")) == []
    assert client.get("/api/v1/jobs").json()["total"] == 0
