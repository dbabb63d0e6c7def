"""The serial trigger box over a pseudo-terminal pair against a fake box thread."""

from __future__ import annotations

import pytest

from instruments.optotrak.errors import TriggerBoxError, TriggerTimeout
from instruments.optotrak.interface import TriggerBox
from instruments.optotrak.sim_trigger import SimulatedTriggerBox as FakeTriggerBox
from instruments.optotrak.trigger import SerialTriggerBox

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def pair(request):
    opts = dict(getattr(request, "param", {}))
    host_timeout = opts.pop("host_timeout", 5.0)
    fake = FakeTriggerBox(**opts)
    box = SerialTriggerBox(fake.port, timeout_s=host_timeout)
    yield fake, box
    box.close()
    fake.close()


def test_identify_arm_fire(pair):
    fake, box = pair
    assert isinstance(box, TriggerBox)
    assert box.identify() == "HUMREP-TRIGGER 1.0"
    box.arm()
    edge = box.fire()
    assert edge.sequence == 1 and fake.edges[0][0] == 1
    # the edge's host time is exact up to the clock mapping's bound (half the best round trip)
    assert abs(edge.t_host_s - fake.edges[0][1]) <= box.sync_uncertainty_s + 1e-6
    assert box.offset_s == pytest.approx(fake.offset_s, abs=box.sync_uncertainty_s + 1e-6)
    box.arm()
    assert box.fire().sequence == 2
    assert fake.received == ["ID?"] + ["PING"] * 5 + ["ARM", "FIRE"] + ["PING"] * 5 + [
        "ARM", "FIRE"]


@pytest.mark.parametrize("pair", [{"reply_delay_s": 0.02}], indirect=True)
def test_a_slow_link_only_widens_the_bound(pair):
    fake, box = pair
    box.arm()
    edge = box.fire()
    assert box.sync_uncertainty_s >= 0.01
    assert abs(edge.t_host_s - fake.edges[0][1]) <= box.sync_uncertainty_s + 1e-6


def test_errors_from_the_box(pair):
    _fake, box = pair
    with pytest.raises(TriggerBoxError, match="fire\\(\\) before arm\\(\\)"):
        box.fire()
    box.arm()
    box.disarm()
    box._armed = True                  # the host thinks it is armed, the box does not
    with pytest.raises(TriggerBoxError, match="FIRE refused: not armed"):
        box.fire()


@pytest.mark.parametrize("pair", [{"silent": True, "host_timeout": 0.3}], indirect=True)
def test_a_box_that_does_not_answer(pair):
    fake, box = pair
    with pytest.raises(TriggerTimeout, match=r"no answer to 'ID\?' within 0\.3 s.*dialout"):
        box.identify()
    assert fake.received == ["ID?"]


def test_a_port_that_does_not_exist(tmp_path):
    with pytest.raises(TriggerBoxError, match="cannot open"):
        SerialTriggerBox(str(tmp_path / "ttyUSB9"))
