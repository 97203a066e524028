"""ament_python package deap_sim: Simulated DEAP bench: the plant (the film model of deap_model stepped between DAC and ADC), its node, and the offline closed loop of a law on the plant."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'deap_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    tests_require=['pytest'],
    zip_safe=True,
    maintainer='deap-bench maintainers',
    maintainer_email='deap-bench@example.org',
    description="Simulated DEAP bench: the plant (the film model of deap_model stepped between DAC and ADC), its node, and the offline closed loop of a law on the plant.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = deap_sim.plant_node:main',
        ],
    },
)
