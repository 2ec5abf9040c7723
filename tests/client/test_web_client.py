"""The web client without a browser: what the server serves on its port, and the Python
viewer's tables and shaders the page takes (`client.webassets`)."""

from __future__ import annotations

import json
import urllib.request

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from client import controls, messages, quality, renderer
from client.webassets import web_assets
from protocol.display import SUBPROTOCOL, Hello, decode, encode
from protocol.display.vocabulary import vocabulary
from server.broadcast import BroadcastConfig, Broadcaster
from server.webclient import WebClient, is_built


def _get(url: str) -> tuple[int, str, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=5) as reply:
            return reply.status, reply.headers["Content-Type"], reply.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers["Content-Type"], exc.read()


async def test_the_display_port_serves_the_page_its_bundle_and_the_vocabulary():
    import asyncio

    web = WebClient()
    async with Broadcaster(BroadcastConfig(port=0, ping_interval_s=None,
                                           http=web.respond)) as b:
        base = f"http://127.0.0.1:{b.port}"
        got = {path: await asyncio.to_thread(_get, base + path)
               for path in ("/", "/vocabulary.json", "/hypercave.js", "/nothing", "/../x")}
        # the websocket on the same port is unchanged
        async with connect(b.url, subprotocols=[SUBPROTOCOL], compression=None) as ws:
            await ws.send(encode(Hello(client="tool")))
            assert decode(await ws.recv()).TYPE == "welcome"
        # a page this server served (same origin, an address) may connect; another may not
        origin = {"Origin": base}
        async with connect(b.url, subprotocols=[SUBPROTOCOL], compression=None,
                           additional_headers=origin) as ws:
            await ws.send(encode(Hello(client="page")))
            assert decode(await ws.recv()).TYPE == "welcome"
        with pytest.raises(InvalidStatus) as err:
            await connect(b.url, subprotocols=[SUBPROTOCOL],
                          additional_headers={"Origin": f"http://127.0.0.1:{b.port + 1}"})
        assert err.value.response.status_code == 403
    status, ctype, body = got["/"]
    assert status == (200 if is_built() else 503) and ctype.startswith("text/html")
    assert json.loads(got["/vocabulary.json"][2]) == json.loads(json.dumps(vocabulary()))
    assert got["/hypercave.js"][0] == (200 if is_built() else 503)
    assert got["/nothing"][0] == 404 and got["/../x"][0] == 404
    assert web.not_found == 2


def test_an_unbuilt_client_says_how_to_build_it(tmp_path):
    (tmp_path / "index.html").write_text("<script src=/hypercave.js></script>")
    web = WebClient(tmp_path)
    status, _, body = web.body("/")
    assert status == 503 and b"make venv" in body
    assert web.body("/hypercave.js")[0] == 503


def test_the_page_takes_the_python_viewers_tables_look_and_shaders():
    assets = json.loads(json.dumps(web_assets()))
    assert assets["controls"]["rotation_keys"]["E"] == ["xw", 1]
    assert assets["controls"]["help_lines"] == controls.HELP_LINES
    assert assets["scene"]["scalar_preference"]["w_depth"] == \
        list(messages.SCALAR_PREFERENCE["w_depth"])
    assert assets["look"]["background"] == list(renderer.RenderOptions().background)
    for variant, src in assets["shaders"].items():
        for stage in ("vertex", "fragment"):
            text = src[stage]
            assert "#version" not in text and "uniform mat4 mvp" not in text, (variant, stage)
            assert f"#define VARIANT_{variant}\n" in text
    assert "hue_map" in assets["shaders"]["HUE"]["fragment"]
    # the canvas's render-quality policy is the Python viewer's, its rungs without samples
    held = quality.RenderQuality(quality.ladder(0))
    assert assets["quality"]["scales"] == [1.0, 0.75, 0.5]
    assert (assets["quality"]["high"], assets["quality"]["window"]) == (held.high, held.window)
    assert assets["quality"]["settleMs"] == 1000 * held.settle_s
