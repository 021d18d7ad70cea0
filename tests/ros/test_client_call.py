"""AffordanceClient.call: a service reply lost right after discovery does not hang a caller
(no ROS needed).

Right after a client finds a service, the server's reply writer may not have matched the
client's reply reader yet; the reply is then dropped and that request never completes.  A
fake service client stands in for DDS: it loses the replies to its first requests and
answers later ones on the next spin.
"""
import time

from o2o_afford_ros.demo.client import AffordanceClient


class _Future:
    def __init__(self):
        self._result = None
        self._done = False

    def done(self):
        return self._done

    def result(self):
        return self._result

    def set_result(self, value):
        self._result, self._done = value, True


class _Service:
    """Loses the replies to the first ``lose`` requests; answers each later one as ``answer(request)``."""

    def __init__(self, lose: int, answer=lambda request: f"reply-to-{request}"):
        self.lose, self.answer = lose, answer
        self.requests, self.pending, self.removed = [], [], []

    def service_is_ready(self):
        return True

    def call_async(self, request):
        future = _Future()
        self.requests.append(request)
        if len(self.requests) > self.lose:
            self.pending.append((future, request))
        return future

    def remove_pending_request(self, future):
        self.removed.append(future)

    def deliver(self):
        for future, request in self.pending:
            future.set_result(self.answer(request))
        self.pending.clear()


class _Executor:
    def __init__(self, service):
        self.service = service

    def spin_once(self, timeout_sec):
        time.sleep(min(timeout_sec, 0.005))
        self.service.deliver()


def _client(service) -> AffordanceClient:
    client = AffordanceClient.__new__(AffordanceClient)      # no rclpy: only what call uses
    client.executor = _Executor(service)
    client._replied = set()
    return client


def test_a_repeatable_request_is_sent_again_until_one_copy_is_answered():
    service = _Service(lose=2)
    assert _client(service).call(service, "get_state", timeout=5.0, resend_s=0.05) == "reply-to-get_state"
    assert service.requests == ["get_state"] * 3
    assert len(service.removed) == 2          # the two lost copies leave no pending request behind


def test_a_request_that_must_run_once_waits_for_an_answered_probe_and_is_sent_once():
    service = _Service(lose=3)
    got = _client(service).call(service, "configure", timeout=5.0, resend_s=0.05, probe="probe")
    assert got == "reply-to-configure"
    assert service.requests == ["probe"] * 4 + ["configure"]


def test_once_a_client_has_an_answer_no_probe_is_sent():
    service = _Service(lose=0)
    client = _client(service)
    assert client.call(service, "configure", timeout=5.0, probe="probe") == "reply-to-configure"
    assert client.call(service, "activate", timeout=5.0, probe="probe") == "reply-to-activate"
    assert service.requests == ["probe", "configure", "activate"]


def test_no_answer_gives_none_after_the_timeout():
    service = _Service(lose=10 ** 6)
    start = time.monotonic()
    assert _client(service).call(service, "get_state", timeout=0.4, resend_s=0.1) is None
    assert 0.4 <= time.monotonic() - start < 2.0 and 3 <= len(service.requests) <= 6
    start = time.monotonic()
    assert _client(service).call(service, "configure", timeout=0.4, resend_s=0.1, probe="probe") is None
    assert 0.4 <= time.monotonic() - start < 2.0 and "configure" not in service.requests
