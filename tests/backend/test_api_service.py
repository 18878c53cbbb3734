"""Service endpoints, the error envelope, OpenAPI."""

from __future__ import annotations

from fastapi.testclient import TestClient


def _is_envelope(doc: dict, code: str) -> None:
    assert set(doc) == {"error"}
    err = doc["error"]
    assert err["code"] == code and isinstance(err["message"], str) and err["message"]
    assert isinstance(err["details"], list)
    for d in err["details"]:
        assert set(d) == {"file", "line", "epoch", "field", "message"}


def test_health_info(client: TestClient) -> None:
    assert client.get("/api/v1/health").json() == {"status": "ok", "database": "ok"}
    info = client.get("/api/v1/info").json()
    assert info["mode"] == "local single-user"
    import fusion

    assert info["version"] == fusion.__version__
    assert info["code_version"].startswith(fusion.__version__)


def test_config_defaults(client: TestClient) -> None:
    from fusion.config import FilterConfig

    doc = client.get("/api/v1/config/defaults").json()
    # the augmented model's defaults ride along for the form (a config carries them only
    # when "model" is "augmented")
    aug = doc["config"].pop("augmented")
    # the processing window is unset by default; the form shows the key all the same
    assert doc["config"].pop("window_gps_sow", None) is None
    assert doc["config"] == FilterConfig().to_dict()
    assert aug == FilterConfig(model="augmented").to_dict()["augmented"]
    assert "noise.q_position_m" in doc["descriptions"]


def test_error_envelopes(client: TestClient) -> None:
    r = client.get("/api/v1/recordings/nope")
    assert r.status_code == 404
    _is_envelope(r.json(), "not_found")
    r = client.get("/api/v1/no/such/endpoint")
    assert r.status_code == 404
    _is_envelope(r.json(), "not_found")
    r = client.get("/api/v1/recordings?limit=0")
    assert r.status_code == 422
    _is_envelope(r.json(), "validation_error")
    assert r.json()["error"]["details"][0]["field"] == "query.limit"
    r = client.get("/api/v1/recordings?sort=colour")
    assert r.status_code == 422 and "colour" in r.json()["error"]["message"]
    r = client.post("/api/v1/recordings", json={"x": 1})
    assert r.status_code == 415
    _is_envelope(r.json(), "unsupported_media_type")
    r = client.delete("/api/v1/health")
    assert r.status_code == 405
    _is_envelope(r.json(), "method_not_allowed")
    r = client.post("/api/v1/comparisons", json={"solution_ids": ["x"]})
    assert r.status_code == 404
    _is_envelope(r.json(), "not_found")


def test_openapi_documents_responses(client: TestClient) -> None:
    spec = client.get("/api/v1/openapi.json").json()
    paths = spec["paths"]
    for p in ("/api/v1/recordings", "/api/v1/recordings/{rec_id}/series/{series}",
              "/api/v1/recordings/{rec_id}/solutions:batch", "/api/v1/solutions/{sol_id}/gps",
              "/api/v1/jobs/{job_id}/events", "/api/v1/comparisons/{comp_id}"):
        assert p in paths, p
    up = paths["/api/v1/recordings"]["post"]
    assert {"200", "201", "413", "422"} <= set(up["responses"])
    assert "multipart/form-data" in up["requestBody"]["content"]
    assert "ErrorEnvelope" in spec["components"]["schemas"]


def test_static_frontend(settings, db, tmp_path) -> None:
    from backend.main import create_app

    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<html>app</html>")
    (dist / "assets" / "app.js").write_text("console.log(1)")
    app = create_app(settings.model_copy(update={"FRONTEND_DIST": dist}), db)
    with TestClient(app) as c:
        assert c.get("/").text == "<html>app</html>"
        assert c.get("/recordings/abc").text == "<html>app</html>"  # client-side route
        assert c.get("/assets/app.js").text == "console.log(1)"
        r = c.get("/api/v1/nothing-here")
        assert r.status_code == 404 and r.json()["error"]["code"] == "not_found"
        assert c.get("/api/v1/health").json()["status"] == "ok"
        assert c.get("/../../etc/passwd").text == "<html>app</html>"
