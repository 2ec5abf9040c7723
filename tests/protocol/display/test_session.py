"""The display protocol's handshake as a pure state machine: who may send what when."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from protocol.display import (
    Control,
    DisplayProtocolError,
    Error,
    ErrorCode,
    Frame,
    Head,
    Hello,
    Session,
    Stats,
    Status,
    ViewState,
    Welcome,
    encode,
)

HELLO = Hello(client="t", role="display")
WELCOME = Welcome(server_version="x", client_id=1, role="display")


def frame() -> Frame:
    return Frame(frame_id=1, sensor_time=0.0, sent_time=0.0,
                 head=Head(position_m=np.zeros(3), quaternion_wxyz=np.array([1.0, 0, 0, 0])),
                 view=ViewState(mode="projection", frame4=np.eye(4), eye_4d=np.zeros(4)))


def handshake() -> tuple[Session, Session]:
    """A client and a server session, the handshake done through bytes."""
    client, server = Session("client"), Session("server")
    assert server.receive(client.send(HELLO)).client == "t"
    assert client.receive(server.send(WELCOME)).client_id == 1
    return client, server


def refused(fn, words: str) -> None:
    with pytest.raises(DisplayProtocolError, match=words) as info:
        fn()
    assert info.value.code == ErrorCode.UNEXPECTED


def test_the_handshake_opens_both_ends_and_remembers_what_was_said():
    client, server = handshake()
    assert client.is_open and server.is_open
    assert client.hello is HELLO and server.hello.role == "display"
    assert server.welcome is WELCOME and client.welcome.server_version == "x"
    # then the scene flows one way and the reports the other
    assert client.receive(server.send(frame())).frame_id == 1
    assert server.receive(client.send(Stats(frame_id=1))).frame_id == 1
    assert server.receive(client.send(Control(mode="toggle"))).mode == "toggle"


def test_the_server_refuses_anything_before_hello_and_a_second_hello():
    server = Session("server")
    refused(lambda: server.receive(encode(Stats(frame_id=1))), "send hello before stats")
    refused(lambda: server.receive(encode(Control())), "send hello before control")
    assert server.state == "new"  # a refused message changes nothing
    server.receive(encode(HELLO))
    refused(lambda: server.receive(encode(HELLO)), "hello was already sent")


def test_each_side_refuses_the_other_sides_messages():
    client, server = handshake()
    refused(lambda: server.receive(encode(frame())), "frame is a server message")
    refused(lambda: client.receive(encode(Stats(frame_id=1))), "stats is a client message")
    refused(lambda: client.send(frame()), "frame is a server message")


def test_the_server_sends_scene_data_only_after_its_welcome_and_one_welcome():
    server = Session("server")
    refused(lambda: server.send(WELCOME), "welcome before the client's hello")
    assert not server.allows("frame") and server.allows("error")
    server.send(Error(code="unexpected", message="refused"))  # an error may go any time
    server.receive(encode(HELLO))
    refused(lambda: server.send(frame()), "frame before welcome")
    refused(lambda: server.send(Status(time=0.0, frame_id=0)), "status before welcome")
    server.send(WELCOME)
    assert server.allows("frame") and server.allows("swap")
    refused(lambda: server.send(WELCOME), "welcome was already sent")


def test_a_client_says_hello_first_and_takes_scene_data_only_after_welcome():
    client = Session("client")
    refused(lambda: client.send(Stats(frame_id=0)), "send hello before stats")
    client.send(HELLO)
    refused(lambda: client.send(HELLO), "hello was already sent")
    refused(lambda: client.receive(encode(frame())), "frame before welcome")
    # a server refusing the hello answers with an error, not a welcome
    assert client.receive(encode(Error(code="unexpected", message="no"))).message == "no"
    client.receive(encode(WELCOME))
    refused(lambda: client.receive(encode(WELCOME)), "welcome was already sent")


def test_malformed_text_and_unknown_input():
    server = Session("server", max_bytes=64)
    with pytest.raises(DisplayProtocolError) as info:
        server.receive("hello")
    assert info.value.code == ErrorCode.NOT_BINARY
    with pytest.raises(DisplayProtocolError):
        server.receive(b"\xc1 not msgpack")
    with pytest.raises(DisplayProtocolError):
        server.receive(encode(Hello(client="x" * 200, role="display")))  # over max_bytes
    # a type from a newer peer: skipped and counted, the state unchanged
    assert server.receive(msgpack.packb({"type": "hologram"})) is None
    assert server.stats.unknown_types and server.state == "new"
    with pytest.raises(ValueError):
        Session("peer")
