"""ament_python package deap_testing: what the tests of the DEAP bench share (graph fixtures, board vectors, the shipped laws)."""

from setuptools import find_packages, setup

package_name = 'deap_testing'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='deap-bench maintainers',
    maintainer_email='deap-bench@example.org',
    description='What the tests of the DEAP bench share: graph fixtures, board vectors, the laws of the shipped '
                'configuration. Not needed to run a bench.',
    license='Apache-2.0',
)
