"""The receive dispatcher: routing, deadlines, unsolicited frames, error frames, death."""

import threading
import time

import can
import pytest

from wamctl.bus import BusEventKind, Dispatcher, make_error_frame, open_bus, parse_bus_spec
from wamctl.errors import BusError, BusOffError, ConfigurationError, PuckTimeoutError
from wamctl.puck import codec
from wamctl.puck.ids import can_id

ARM = [(i, 3) for i in range(1, 8)]


def positions_responder(
    bus: can.BusABC, stop: threading.Event, skip: int | None = None
) -> threading.Thread:
    def run():
        while not stop.is_set():
            msg = bus.recv(0.05)
            if msg is None:
                continue
            if msg.arbitration_id == 0x404 and bytes(msg.data) == b"\x30":
                for i in reversed(range(1, 8)):  # arrival order must not matter
                    if i != skip:
                        bus.send(
                            can.Message(
                                arbitration_id=can_id(i, 3, group=True),
                                data=codec.encode_position(-i),
                                is_extended_id=False,
                            )
                        )
            elif msg.arbitration_id < 0x20 and len(msg.data) == 1:
                n, prop = msg.arbitration_id, msg.data[0]
                bus.send(
                    can.Message(
                        arbitration_id=can_id(n, 6, group=True),
                        data=codec.encode_reply(prop, n * 10),
                        is_extended_id=False,
                    )
                )

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


@pytest.fixture
def pair(channel):
    host = open_bus(f"virtual:{channel}")
    peer = open_bus(f"virtual:{channel}")
    stop = threading.Event()
    yield host, peer, stop
    stop.set()
    host.shutdown()
    peer.shutdown()


def test_group_request_collects_seven_replies_by_source(pair):
    host, peer, stop = pair
    positions_responder(peer, stop)
    with Dispatcher(host) as d:
        for _ in range(50):
            replies = d.request(codec.make_get_positions(), ARM, timeout=0.5)
            assert {k: codec.decode_position(v.data) for k, v in replies.items()} == {
                (i, 3): -i for i in range(1, 8)
            }
        assert d.stats()["unsolicited"] == 0


def test_missing_reply_times_out_with_the_puck_named(pair):
    host, peer, stop = pair
    positions_responder(peer, stop, skip=5)
    with Dispatcher(host) as d:
        t0 = time.monotonic()
        with pytest.raises(PuckTimeoutError, match=r"\[5\]") as info:
            d.request(codec.make_get_positions(), ARM, timeout=0.05)
        assert time.monotonic() - t0 < 0.5
        assert info.value.missing == [(5, 3)]
        # received maps every expected key; only the six that answered hold a frame
        got = {k for k, frames in info.value.received.items() if frames}
        assert got == {k for k in ARM if k != (5, 3)}
        assert info.value.received[(5, 3)] == []
        partial = d.request(codec.make_get_positions(), ARM, timeout=0.05, partial=True)
        assert sorted(partial) == [k for k in ARM if k != (5, 3)]


def test_match_filters_replies_to_other_properties(pair):
    host, peer, stop = pair
    positions_responder(peer, stop)
    with Dispatcher(host) as d:
        # two GETs to the same puck: each waiter takes only its own property's reply
        w_stat = d.expect([(3, 6)], match=lambda m: m.data[0] & 0x7F == 5)
        w_vers = d.expect([(3, 6)], match=lambda m: m.data[0] & 0x7F == 0)
        d.send(codec.make_get(3, 0))
        d.send(codec.make_get(3, 5))
        assert codec.decode_reply(w_stat.wait(0.5)[(3, 6)][0].data, 5) == 30
        assert codec.decode_reply(w_vers.wait(0.5)[(3, 6)][0].data, 0) == 30


def test_unsolicited_frames_are_counted_not_queued(pair):
    host, peer, stop = pair
    with Dispatcher(host) as d:
        for _ in range(1000):
            peer.send(
                can.Message(arbitration_id=0x540, data=b"\x01", is_extended_id=False)
            )  # safety broadcast
        peer.send(
            can.Message(arbitration_id=0x123, data=b"", is_extended_id=False)
        )  # to a node id: not from a puck
        deadline = time.monotonic() + 2
        while d.frames_received < 1001 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert d.unsolicited[(10, 0)] == 1000
        assert d.unsolicited["foreign"] == 1
        assert not d._waiters


def test_late_reply_does_not_leak_into_the_next_request(pair):
    host, peer, stop = pair
    with Dispatcher(host) as d:
        with pytest.raises(PuckTimeoutError):
            d.request(codec.make_get(3, 5), [(3, 6)], timeout=0.01)
        peer.send(
            can.Message(
                arbitration_id=can_id(3, 6, group=True),
                data=codec.encode_reply(5, 1),
                is_extended_id=False,
            )
        )
        time.sleep(0.05)
        assert d.unsolicited[(3, 6)] == 1


def test_error_frames_become_typed_events_and_bus_off_blocks_sends(pair):
    host, peer, stop = pair
    seen = []
    with Dispatcher(host) as d:
        d.on_event(seen.append)
        peer.send(make_error_frame(BusEventKind.ERROR_PASSIVE))
        peer.send(make_error_frame(BusEventKind.BUS_OFF))
        deadline = time.monotonic() + 2
        while not d.bus_off and time.monotonic() < deadline:
            time.sleep(0.005)
        with pytest.raises(BusOffError):
            d.send(codec.make_get(1, 5))
        peer.send(make_error_frame(BusEventKind.RESTARTED))
        deadline = time.monotonic() + 2
        while d.bus_off and time.monotonic() < deadline:
            time.sleep(0.005)
        d.send(codec.make_get(1, 5))
        assert [e.kind for e in seen] == [
            BusEventKind.ERROR_PASSIVE,
            BusEventKind.BUS_OFF,
            BusEventKind.RESTARTED,
        ]


class _DyingBus(can.BusABC):
    def __init__(self):
        super().__init__(channel="dying")
        self.calls = 0

    def recv(self, timeout=None):
        self.calls += 1
        if self.calls > 3:
            raise OSError(104, "Connection reset by peer")
        time.sleep(0.001)
        return None

    def send(self, msg, timeout=None):
        pass

    def _recv_internal(self, timeout):  # pragma: no cover - recv is overridden
        return None, False


def test_reader_death_is_reraised_on_the_next_call():
    bus = _DyingBus()
    d = Dispatcher(bus)
    deadline = time.monotonic() + 2
    while d.alive and time.monotonic() < deadline:
        time.sleep(0.005)
    with pytest.raises(BusError, match="Connection reset") as info:
        d.send(codec.make_get(1, 5))
    assert isinstance(info.value.__cause__, OSError)
    d.close()
    can.BusABC.shutdown(bus)


def test_pending_wait_is_woken_by_reader_death():
    class SlowDeath(_DyingBus):
        def recv(self, timeout=None):
            time.sleep(0.05)
            raise OSError("gone")

    bus = SlowDeath()
    d = Dispatcher(bus)
    t0 = time.monotonic()
    with pytest.raises(BusError, match="gone"):
        d.request(codec.make_get(1, 5), [(1, 6)], timeout=5.0)
    assert time.monotonic() - t0 < 1.0
    d.close()
    can.BusABC.shutdown(bus)


def test_closed_dispatcher_refuses_calls(pair):
    host, _, _ = pair
    d = Dispatcher(host)
    d.close()
    with pytest.raises(BusError, match="closed"):
        d.send(codec.make_get(1, 5))


@pytest.mark.parametrize(
    "spec",
    [
        "",
        "virtual",
        "nope:x",
        "virtual:",
        "remote:http://127.0.0.1:1/",
        "remote:ws://10.0.0.1:5000/",
        "remote:ws://127.0.0.1/",
    ],
)
def test_bad_bus_specs_are_configuration_errors(spec):
    with pytest.raises(ConfigurationError):
        parse_bus_spec(spec)


def test_remote_spec_parsing():
    assert str(parse_bus_spec("remote:ws://127.0.0.1:54701/")) == "remote:ws://127.0.0.1:54701/"
    assert parse_bus_spec("remote:ws://10.0.0.1:5000/", allow_non_loopback=True).kind == "remote"
    assert parse_bus_spec("socketcan:wamcan0").channel == "wamcan0"


def test_unreachable_remote_server_is_a_bus_error():
    from tests.bus.conftest import free_port

    with pytest.raises(BusError, match="cannot open"):
        open_bus(f"remote:ws://127.0.0.1:{free_port()}/")


@pytest.mark.remote
def test_second_process_over_python_can_remote(remote_peer):
    url, _ = remote_peer
    bus = open_bus(f"remote:{url}")
    with Dispatcher(bus, own_bus=True) as d:
        for _ in range(20):
            replies = d.request(codec.make_get_positions(), ARM, timeout=1.0)
            assert {k[0]: codec.decode_position(v.data) for k, v in replies.items()} == {
                i: 100 * i for i in range(1, 8)
            }
        assert (
            codec.decode_reply(
                d.request(codec.make_get(4, 5), [(4, 6)], timeout=1.0)[(4, 6)].data, 5
            )
            == 2
        )


@pytest.mark.remote
def test_server_killed_gives_bus_error_not_a_hang(remote_peer):
    url, proc = remote_peer
    bus = open_bus(f"remote:{url}")
    d = Dispatcher(bus, own_bus=True)
    d.request(codec.make_get_positions(), ARM, timeout=1.0)
    proc.kill()
    proc.wait(5)
    t0 = time.monotonic()
    with pytest.raises(BusError):
        for _ in range(100):  # the first sends may still be buffered by the kernel
            d.request(codec.make_get_positions(), ARM, timeout=0.2)
    assert time.monotonic() - t0 < 10
    d.close()


def test_inline_reader_serves_its_own_waits_and_other_threads(pair):
    host, peer, stop = pair
    positions_responder(peer, stop)
    with Dispatcher(host) as d:
        other: dict = {}

        def other_thread():
            # while the inline thread owns the bus, this thread's reply is routed by its pumps
            other["value"] = codec.decode_reply(
                d.request(codec.make_get(4, 5), [(4, 6)], timeout=2.0)[(4, 6)].data, 5
            )

        with d.inline():
            t = threading.Thread(target=other_thread)
            t.start()
            for _ in range(200):
                replies = d.request(codec.make_get_positions(), ARM, timeout=0.5)
                assert len(replies) == 7
                if "value" in other:
                    break
            t.join(2)
        assert other["value"] == 40
        # after the block the reader thread reads again
        assert len(d.request(codec.make_get_positions(), ARM, timeout=0.5)) == 7


def test_inline_reader_death_raises_bus_error_not_a_hang():
    class DiesWhenInline(_DyingBus):
        inline = False

        def recv(self, timeout=None):
            if self.inline:
                raise OSError("socket closed under the control loop")
            time.sleep(0.001)
            return None

    bus = DiesWhenInline()
    d = Dispatcher(bus, poll=0.01)
    with d.inline():
        bus.inline = True
        t0 = time.monotonic()
        with pytest.raises(BusError, match="socket closed"):
            d.request(codec.make_get(1, 5), [(1, 6)], timeout=5.0)
        assert time.monotonic() - t0 < 1.0
    with pytest.raises(BusError):
        d.send(codec.make_get(1, 5))
    d.close()
    can.BusABC.shutdown(bus)
