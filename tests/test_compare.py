import json

from bvhlab.cli import main


def test_compare_report_has_every_field(tmp_path):
    out_json, out_html = tmp_path / "c.json", tmp_path / "c.html"
    assert (
        main(
            [
                "compare",
                "icosphere:2000",
                "--size",
                "32",
                "--frames",
                "2",
                "--json",
                str(out_json),
                "--html",
                str(out_html),
            ]
        )
        == 0
    )
    rows = json.loads(out_json.read_text())
    ours = [r for r in rows if "sah_cost" in r]
    assert {r["setting"] for r in ours} >= {"naive", "sah (full sweep)", "binned 4", "binned 64"}
    for r in ours:
        assert set(r) >= {
            "build_ms",
            "sah_cost",
            "nodes_per_ray",
            "tris_per_ray",
            "mrays_per_s",
            "bytes_per_triangle",
            "agreement",
        }
        assert r["agreement"] == 1.0
    page = out_html.read_text()
    assert page.count("<svg") == 3 and "data:image/png;base64" in page
