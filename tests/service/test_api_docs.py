"""/docs: Swagger UI from the installed package, under a strict policy: nothing from
another origin, no inline script, and it works offline."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient

from socm.service import FleetStore, create_app


def test_the_api_docs_load_only_their_own_assets(tmp_path, paper_file):
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}")
    store.open(paper_file.read_bytes())
    with TestClient(create_app(store, sweep_every=3600)) as http:
        page = http.get("/docs")
        assert page.status_code == 200
        policy = page.headers["content-security-policy"]
        assert "script-src" not in policy and "default-src 'self'" in policy  # scripts: own
        assert "unsafe-inline" not in policy.split("style-src")[0]
        html = page.text
        assert "<script>" not in html and "http" not in html  # no inline script, no CDN
        for asset in re.findall(r'(?:src|href)="([^"]+)"', html):
            got = http.get(asset)
            assert got.status_code == 200 and len(got.content) > 100, asset
            assert got.headers["content-security-policy"] == policy
        assert "SwaggerUIBundle" in http.get("/docs/assets/swagger-ui-bundle.js").text
        assert http.get("/redoc").status_code == 404
        assert http.get("/openapi.json").json()["info"]["title"] == "socm fleet service"
    store.close()
