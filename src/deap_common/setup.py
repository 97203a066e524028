"""ament_python package deap_common: the node plumbing every deap-bench node shares (no simulator)."""

from setuptools import find_packages, setup

package_name = 'deap_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    tests_require=['pytest'],
    zip_safe=True,
    maintainer='deap-bench maintainers',
    maintainer_email='deap-bench@example.org',
    description='Node plumbing every deap-bench node shares: parameter specs, checks, parameters/QoS/spinning, '
                'raw CDR readers, clocks, SCHED_FIFO, the plant-driver wire topics. No simulator.',
    license='Apache-2.0',
)
