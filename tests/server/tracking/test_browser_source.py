"""The headset as the tracker: `pose` messages over a real socket, validated, authorised, one
driver at a time, and yielded as the chassis' Samples."""

from __future__ import annotations

import asyncio
import math

import msgpack
import numpy as np
from websockets.asyncio.client import connect

from protocol.display import SUBPROTOCOL, DevicePose, Hello, Pose, decode, encode
from server.broadcast import BroadcastConfig, Broadcaster
from server.tracking.browser import HEAD, LEFT, RIGHT, BrowserSource

TOKEN = "s3cret-token-of-the-cave"


def pose(x: float = 0.0, buttons: int = 0) -> Pose:
    """A head at x with both controllers, the right one's buttons given."""
    def device(dx: float, bits: int = 0) -> DevicePose:
        return DevicePose(np.array([x + dx, 1.2, 0.0]), np.array([1.0, 0.0, 0.0, 0.0]), bits)
    return Pose(time=1.7e9, head=device(0.0), left=device(-0.25), right=device(0.25, buttons))


async def client(url: str, token: str | None = None):
    ws = await connect(url, subprotocols=[SUBPROTOCOL], compression=None)
    await ws.send(encode(Hello(client="headset", token=token)))
    assert decode(await ws.recv()).TYPE == "welcome"
    return ws


async def reply(ws) -> object:
    """The next message that is not scene data."""
    while True:
        msg = decode(await asyncio.wait_for(ws.recv(), 3))
        if msg.TYPE not in ("mesh", "frame"):
            return msg


async def test_only_an_authorised_client_drives_and_bad_poses_are_refused_and_counted():
    source = BrowserSource()
    cfg = BroadcastConfig(port=0, ping_interval_s=None, control_token=TOKEN,
                          poses=source.offer_pose)
    async with Broadcaster(cfg) as b:
        stranger = await client(b.url)
        await stranger.send(encode(pose()))
        err = await reply(stranger)
        assert (err.code, err.ref_type) == ("unauthorized", "pose")
        assert source.driver is None

        headset = await client(b.url, TOKEN)
        await headset.send(encode(pose(0.1, buttons=0b01)))
        second = await client(b.url, TOKEN)
        await asyncio.sleep(0.2)
        await second.send(encode(pose(0.5)))
        err = await reply(second)
        assert err.code == "unexpected" and "drives the view" in err.message

        # malformed: a NaN position and a zero quaternion, each named; the connection stays
        body = msgpack.unpackb(encode(pose()))
        body["head"]["position_m"][0] = math.nan
        await headset.send(msgpack.packb(body))
        err = await reply(headset)
        assert err.code == "bad_field" and "head.position_m" in err.message
        body = msgpack.unpackb(encode(pose()))
        body["right"]["quaternion_wxyz"] = [0, 0, 0, 0]
        await headset.send(msgpack.packb(body))
        err = await reply(headset)
        assert err.code == "bad_field" and "not a unit quaternion" in err.message
        await headset.send(encode(pose(0.2)))
        await asyncio.sleep(0.2)
        for ws in (stranger, headset, second):
            await ws.close()
    assert b.counters.poses_accepted == 2
    assert b.counters.poses_refused == 2
    assert b.counters.errors.get("bad_field") == 2

    sample = await anext(source.samples())
    assert [s.address for s in sample.sensors] == [HEAD, LEFT, RIGHT]
    assert np.allclose(sample.sensor(HEAD).position_m, [0.2, 1.2, 0.0])
    await source.close()


async def test_a_server_without_the_browser_tracker_takes_no_poses():
    async with Broadcaster(BroadcastConfig(port=0, ping_interval_s=None)) as b:
        ws = await client(b.url)
        await ws.send(encode(pose()))
        err = await reply(ws)
        assert err.code == "unexpected" and "--tracker browser" in err.message
        await ws.close()
    assert b.counters.poses_refused == 1


def test_the_driver_hands_over_once_it_is_silent():
    source = BrowserSource(idle_s=1.0)
    assert source.offer_pose(1, pose(), now=10.0) is None
    assert source.offer_pose(2, pose(), now=10.5) is not None
    assert source.offer_pose(2, pose(), now=11.1) is None and source.driver == 2
    assert source.refused == 1
