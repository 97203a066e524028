"""ament_python package deap_bench: Nodes of the DEAP bench: the MCAP recorder and player, the experiment runner, the live view, the composed bench and the one-command demo."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'deap_bench'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
        ('share/' + package_name + '/config/experiments', glob('config/experiments/*.yaml')),
        ('share/' + package_name + '/config/dds', glob('config/dds/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    tests_require=['pytest'],
    zip_safe=True,
    maintainer='deap-bench maintainers',
    maintainer_email='deap-bench@example.org',
    description="Nodes of the DEAP bench: the MCAP recorder and player, the experiment runner, the live view, the composed bench and the one-command demo.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = deap_bench.recorder_node:main',
            'player = deap_bench.player_node:main',
            'experiment = deap_bench.experiment_node:main',
            'analyze = deap_bench.moved:analyze',
            'identify = deap_bench.moved:identify',
            'demo = deap_bench.demo:main',
            'bench = deap_bench.composed:main',
            'hil = deap_bench.hil:main',
            'live = deap_bench.live_node:main',
            'sweep = deap_study.sweep_cli:main',
            'tune = deap_study.tune:main',
            'replay_case = deap_study.replay:main',
            'export = deap_bag.export:main',
            'info = deap_bag.info:main',
        ],
    },
)
