"""TLS: with a certificate the server speaks only wss://, so the control token never crosses the
render network in clear; screens and probes check the certificate; the real viewer draws over it.
Certificates come from a throwaway CA made for the test (trustme)."""

from __future__ import annotations

import asyncio
import logging
import ssl

import numpy as np
import pytest
import trustme
from PIL import Image

from hypercave.cli import main as cli_main
from protocol.display import Control
from server.app import ServerApp
from server.config import ConfigError, ServerConfig
from server.tokens import new_token
from tests.display_probe import DisplayProbe


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """(CA file, certificate file, key file) for 127.0.0.1 and localhost."""
    folder = tmp_path_factory.mktemp("pki")
    ca = trustme.CA()
    cert = ca.issue_cert("127.0.0.1", "localhost")
    ca.cert_pem.write_to_path(str(folder / "ca.pem"))
    cert.private_key_pem.write_to_path(str(folder / "key.pem"))
    cert.cert_chain_pems[0].write_to_path(str(folder / "cert.pem"))
    for pem in cert.cert_chain_pems[1:]:
        pem.write_to_path(str(folder / "cert.pem"), append=True)
    return folder / "ca.pem", folder / "cert.pem", folder / "key.pem"


def _tls_config(pki, **fields) -> ServerConfig:
    _, cert, key = pki
    return ServerConfig(tracker="sim", listen="127.0.0.1:0", tls_cert=str(cert),
                        tls_key=str(key), **fields)


async def test_wss_only_and_the_certificate_checked(pki, rec):
    ca, _, _ = pki
    token = new_token()
    trusted = ssl.create_default_context(cafile=str(ca))
    async with ServerApp(_tls_config(pki, control_token=token)) as app:
        assert app.url.startswith("wss://127.0.0.1:")
        async with DisplayProbe(app.url, "wall", ssl=trusted) as screen, \
                DisplayProbe(app.url, "panel", role="control", token=token,
                             ssl=trusted) as panel:
            assert panel.state.welcome.control_allowed
            await panel.send(Control(mode="slice"))
            assert await screen.wait_for(
                lambda s: s.frames and s.frames[-1].frame.view.mode == "slice")
        # A client that does not trust the certificate, and one speaking plain ws://, get in
        # nowhere: the handshake fails before any message.
        with pytest.raises(ssl.SSLCertVerificationError):
            await DisplayProbe(app.url, "stranger", ssl=ssl.create_default_context()).connect()
        with pytest.raises(Exception) as plain:  # noqa: PT011 - websockets' own error types
            await DisplayProbe(app.url.replace("wss://", "ws://"), "plain").connect(2.0)
        assert app.broadcaster.clients() == 0
    rec("security", "TLS: wss:// with a certificate", 4,
        "token-bearing control over wss:// applied; an untrusting client refused "
        f"(certificate verify failed); plain ws:// refused ({type(plain.value).__name__})")


async def test_the_viewer_draws_over_wss(pki, tmp_path):
    ca, _, _ = pki
    png = tmp_path / "tls.png"
    async with ServerApp(_tls_config(pki)) as app:
        argv = ["view", "--server", app.url, "--tls-ca", str(ca), "--headless", "--frames",
                "3", "--screenshot", str(png), "--size", "320x180", "--timeout", "30"]
        assert await asyncio.to_thread(cli_main, argv) == 0
        assert app.broadcaster.counters.connections == 1  # the viewer, over wss://
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    lit = img.max(axis=2) > 40
    assert 0.01 < lit.mean() < 0.9, lit.mean()  # the object is there, not a blank wall


def test_tls_settings_checked_at_start(pki, tmp_path, caplog):
    _, cert, key = pki
    with pytest.raises(ConfigError, match="tls_cert and tls_key go together"):
        ServerConfig(tls_cert=str(cert)).secure()
    with pytest.raises(ConfigError, match="cannot load the TLS certificate"):
        ServerConfig(tls_cert=str(cert), tls_key=str(tmp_path / "missing.pem")).secure()
    (tmp_path / "junk.pem").write_text("not a key")
    with pytest.raises(ConfigError, match="cannot load the TLS certificate"):
        ServerConfig(tls_cert=str(cert), tls_key=str(tmp_path / "junk.pem")).secure()
    path = tmp_path / "s.toml"
    path.write_text(f'[server]\ntls_cert = "{cert}"\ntls_key = "{key}"\n')
    assert cli_main(["serve", "--config", str(path), "--tls-key", str(tmp_path / "x")]) == 2
    caplog.set_level(logging.WARNING)
    ServerApp(ServerConfig(tracker="sim", listen="0.0.0.0:0", control_token=new_token()))
    assert "crosses the network in clear" in caplog.text
