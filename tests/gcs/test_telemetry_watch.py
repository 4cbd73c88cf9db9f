"""The live run's telemetry watch: a message unheard for three of its periods (2 s at least)
is reported stale once, and back once, never during the grace after a request or while
the link is down."""

from concurrent.futures import Future

from gcs.live.telemetry_watch import ARRIVAL_GRACE_S, TelemetryWatch, stale_after_s


class Hub:
    """Only what the watch uses: requests resolve at once; ages are set by the test."""

    def __init__(self) -> None:
        self.ages: dict[str, float] = {}
        self.requests: list = []

    def request_telemetry(self, sysid, rates):
        self.requests.append((sysid, dict(rates)))
        f = Future()
        f.set_result("ok")
        return f

    def message_ages(self, sysid):
        return dict(self.ages)


def test_stale_after_three_periods_but_never_under_two_seconds():
    assert stale_after_s(4.0) == 2.0 and stale_after_s(1.0) == 3.0 and stale_after_s(0.1) == 30.0


def test_a_position_gone_quiet_is_reported_once_then_back_once():
    hub = Hub()
    w = TelemetryWatch(hub, {"GLOBAL_POSITION_INT": 4.0, "SYS_STATUS": 1.0})
    w.request(2, now=100.0)
    assert hub.requests == [(2, {"GLOBAL_POSITION_INT": 4.0, "SYS_STATUS": 1.0})] and w.done() == [(2, "ok")]
    hub.ages = {"GLOBAL_POSITION_INT": 9.0}          # nothing yet: within the grace, no verdict
    assert w.check(2, 100.0 + ARRIVAL_GRACE_S - 0.1, link_ok=True) == []
    hub.ages = {"GLOBAL_POSITION_INT": 0.2, "SYS_STATUS": 0.5}
    assert w.check(2, 104.0, link_ok=True) == []
    hub.ages = {"GLOBAL_POSITION_INT": 2.5, "SYS_STATUS": 0.5}
    assert w.check(2, 105.0, link_ok=True) == [("GLOBAL_POSITION_INT", "stale", 2.5)]
    hub.ages = {"GLOBAL_POSITION_INT": 4.0, "SYS_STATUS": 0.5}
    assert w.check(2, 106.0, link_ok=True) == []     # said once
    assert w.check(2, 107.0, link_ok=False) == []    # link lost: that report covers it
    hub.ages = {"GLOBAL_POSITION_INT": 0.1, "SYS_STATUS": 0.5}
    assert w.check(2, 108.0, link_ok=True) == [("GLOBAL_POSITION_INT", "back", 0.1)]


def test_a_message_never_heard_counts_from_the_request():
    hub = Hub()
    w = TelemetryWatch(hub, {"SYS_STATUS": 1.0})
    w.request(1, now=0.0)
    assert w.check(1, 3.5, link_ok=True) == [("SYS_STATUS", "stale", 3.5)]
    # A new request (the link came back) gives it a new grace.
    w.request(1, now=10.0)
    assert w.check(1, 11.0, link_ok=True) == []
