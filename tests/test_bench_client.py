"""The demo's client against peers the test controls: a start whose reply is lost, a hold that an
experiment overtakes."""

from __future__ import annotations

import time

from std_msgs.msg import Float64

from deap_bench.bench_client import BenchClient
from deap_common import rosutil

#: A Trigger server that takes the request and never answers (as when rclpy fails to send a reply
#: on a loaded machine), saying so in its output.
SILENT_SERVER = '''
import time, rclpy
from std_srvs.srv import Trigger
rclpy.init()
node = rclpy.create_node('silent_start')
def never_answer(request, response):
    print('start requested', flush=True)
    time.sleep(60.0)
    return response
node.create_service(Trigger, '/experiment/start', never_answer)
print('serving', flush=True)
rclpy.spin(node)
'''


def test_a_start_whose_reply_is_lost_costs_no_attempt(ros_graph):
    """The server shows it got the request; the client stops waiting for the lost reply at once,
    not after the attempt's time, in which an experiment already plays its profile."""
    server = ros_graph.launch_python(SILENT_SERVER, name='silent-start')
    server.wait_output('serving', timeout=30.0)
    attempt_s = 60.0
    with BenchClient(ros_graph.domain_id, name='client') as client:
        start = time.monotonic()
        client.trigger_until('/experiment/start', 120.0, attempt_s, lambda: 'start requested' in server.output())
        waited_s = time.monotonic() - start
    assert 'start requested' in server.output()
    assert waited_s < attempt_s / 2, waited_s     # without the check during the wait: the whole attempt


def test_an_experiment_moving_on_ends_the_hold_at_once(ros_graph):
    """The client holds 4.3 N at 20 Hz; another publisher's 4.0 N ends the hold in the client's spin
    thread, whatever its caller does, so no held 4.3 N follows the experiment's 4.0 N for long."""
    probe = ros_graph.probe
    seen = probe.subscribe(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    experiment = probe.publisher(Float64, '/force_setpoint', rosutil.RELIABLE_QOS)
    with BenchClient(ros_graph.domain_id, name='client') as client:
        client._hold_msg = Float64(data=4.3)            # hold_setpoint without a controller to wait for
        seen.wait_for(lambda msgs: sum(m.data == 4.3 for m in msgs) >= 5, 30.0, 'the held 4.3 N')
        probe.wait_for_subscribers(experiment, 2, timeout=30.0)   # the client's and the probe's
        experiment.publish(Float64(data=4.0))
        client.wait_until(lambda: client._hold_msg is None, 10.0, 'the hold ended')
        seen.wait_for(lambda msgs: any(m.data == 4.0 for m in msgs), 10.0, 'the 4.0 N')
        client.spin_for(0.5)                            # the hold's 20 Hz would send ten more in this
    values = [m.data for m in seen.snapshot()[0]]
    after = values[values.index(4.0) + 1:]
    assert after.count(4.3) <= 1, values[-15:]          # one may have been under way when 4.0 came
