"""The Zenoh session's options: endpoints checked before a session retries them for ever,
a connecting end that listens nowhere, and what a waiting end says."""

import json
import time

import pytest
import zenoh

from console.links.zenoh_link import (
    NobodyThere,
    PatientSession,
    ZenohOptions,
    check_endpoint,
    connection_said,
    open_session,
)
from console.web.ports import free_port


@pytest.mark.parametrize("endpoint", [
    "tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/vehicle.local:7447", "udp/10.0.0.2:7447",
    "tls/arm-1:7447#iface=eth0", "quic/192.168.2.1:7447?prio=1", "unixsock-stream//tmp/z",
])
def test_endpoints_a_session_can_use_pass_unchanged(endpoint):
    assert check_endpoint(endpoint) == endpoint


@pytest.mark.parametrize("endpoint, reason", [
    ("tcp/999.1.2.3:1", "names no host"),
    ("tcp/[zz]:1", "names no host"),
    ("tcp/:7447", "names no host"),
    ("tcp/a_b:1", "names no host"),
    ("tcp/127.0.0.1", "needs a port"),
    ("tcp/host:99999", "needs a port"),
    ("127.0.0.1:7447", "PROTOCOL/ADDRESS"),
    ("", "PROTOCOL/ADDRESS"),
])
def test_an_endpoint_no_session_could_reach_is_refused_with_the_reason(endpoint, reason):
    with pytest.raises(ValueError, match=reason):
        check_endpoint(endpoint)


def test_a_connecting_end_is_a_client_that_listens_nowhere():
    # (A peer that listens nowhere gets nothing routed to it by a router.)
    cfg = ZenohOptions(connect=("tcp/127.0.0.1:7447",)).config()
    assert json.loads(cfg.get_json("mode")) == "client"
    assert json.loads(cfg.get_json("listen/endpoints")) == []
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]


def test_what_a_waiting_end_says():
    options = ZenohOptions(connect=("tcp/10.0.0.2:7447",))
    assert connection_said(options, False, False) == \
        "connecting to tcp/10.0.0.2:7447, nobody there yet (retrying)"
    assert connection_said(options, True, False) == "connected"
    assert connection_said(options, False, True) == "connection lost; retrying tcp/10.0.0.2:7447"
    assert connection_said(options, True, True) == "connected again"


@pytest.mark.socket
def test_a_patient_session_opens_when_its_peer_comes_and_declares_once():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    declared: list[zenoh.Session] = []
    patient = PatientSession(ZenohOptions(connect=(endpoint,)), declared.append)
    listener = None
    try:
        assert patient.session is None and not declared and not patient.reaches_anyone()
        listener = open_session(ZenohOptions(listen=(endpoint,)))
        deadline = time.monotonic() + 30
        while patient.session is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert patient.session is not None and declared == [patient.session]
        assert patient.reaches_anyone() and not patient.failed
    finally:
        undeclared: list[bool] = []
        patient.close(lambda: undeclared.append(True))
        if listener is not None:
            listener.close()
    assert undeclared == [True] and patient.session is None


@pytest.mark.socket
def test_a_patient_session_closed_while_waiting_stops_trying():
    patient = PatientSession(ZenohOptions(connect=(f"tcp/127.0.0.1:{free_port()}",)),
                             lambda _s: pytest.fail("declared with nobody there"))
    undeclared: list[bool] = []
    patient.close(lambda: undeclared.append(True))
    assert not undeclared and patient.session is None
    assert patient._thread is not None and not patient._thread.is_alive()


@pytest.mark.socket
def test_nobody_there_is_told_apart_from_what_waiting_would_not_cure():
    with pytest.raises(NobodyThere):
        open_session(ZenohOptions(connect=(f"tcp/127.0.0.1:{free_port()}",)))
    # A TLS endpoint without its certificate: raised at once, never retried.
    with pytest.raises(RuntimeError) as raised:
        PatientSession(ZenohOptions(listen=(f"tls/127.0.0.1:{free_port()}",)),
                       lambda _s: None)
    assert not isinstance(raised.value, NobodyThere)
