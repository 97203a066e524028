"""Every node's config/*.yaml holds exactly the parameters the node declares, with
the node's own defaults.

A value that only the YAML holds would leave ``ros2 run`` without
``--params-file`` on a different bench than the documented one; a key the
node does not declare would be silently ignored.
"""

from pathlib import Path

import pytest
import yaml

from deap_control import controller_node
from deap_control.settings import CONTROLLER_PARAMS
from deap_driver import hv_amplifier_node, load_cell_node
from deap_driver.hv_safety import HV_SAFETY_PARAMS
from deap_driver.load_cell_logic import LOAD_CELL_PARAMS
from deap_sim import plant_node

SRC = Path(__file__).resolve().parents[1] / 'src'

CASES = [
    ('deap_sim/config/plant.yaml', 'plant',
     plant_node.NODE_PARAMS + plant_node.model_param_specs()),
    ('deap_driver/config/load_cell.yaml', 'load_cell',
     load_cell_node.NODE_PARAMS + LOAD_CELL_PARAMS + load_cell_node._serial_specs()),
    ('deap_driver/config/hv_amplifier.yaml', 'hv_amplifier',
     hv_amplifier_node.NODE_PARAMS + HV_SAFETY_PARAMS + hv_amplifier_node._serial_specs()),
    ('deap_control/config/force_controller.yaml', 'force_controller',
     controller_node.NODE_PARAMS + CONTROLLER_PARAMS),
]


def flatten(tree: dict, prefix: str = '') -> dict:
    flat = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f'{prefix}{key}.'))
        else:
            flat[prefix + key] = value
    return flat


@pytest.mark.parametrize('path,node,specs', CASES, ids=[case[1] for case in CASES])
def test_yaml_matches_declared_defaults(path, node, specs):
    values = flatten(yaml.safe_load((SRC / path).read_text())[node]['ros__parameters'])
    declared = {spec.name: spec.default for spec in specs}
    unknown = set(values) - set(declared)
    assert not unknown, f'keys the node does not declare: {sorted(unknown)}'
    missing = set(declared) - set(values)
    assert not missing, f'tunables without a default in {path}: {sorted(missing)}'
    for name, value in values.items():
        assert value == pytest.approx(declared[name]) if isinstance(value, float) \
            else value == declared[name], name


@pytest.mark.parametrize('profile', ['fastdds_localhost.xml', 'fastdds_network.xml'])
def test_the_dds_profiles_give_every_socket_4_mib(profile):
    """With the OS's 208 KiB a busy machine's receive thread overflows its socket and drops
    datagrams, and a reliable topic then stops until the sample is repaired (docs/dds.md)."""
    import xml.etree.ElementTree as ET
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(SRC / 'deap_bench' / 'config' / 'dds' / profile).getroot()
    descriptors = root.findall('f:transport_descriptors/f:transport_descriptor', ns)
    assert len(descriptors) == 1
    sizes = {tag: int(descriptors[0].find(f'f:{tag}', ns).text) for tag in ('sendBufferSize', 'receiveBufferSize')}
    assert sizes == {'sendBufferSize': 4 * 1024 * 1024, 'receiveBufferSize': 4 * 1024 * 1024}
