"""ament_python package deap_bag: MCAP bags of the DEAP bench: writer, reader, scanner, recovery and
the run configuration they carry. No ROS client library, no analysis."""

from setuptools import find_packages, setup

package_name = 'deap_bag'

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
    description=('MCAP bags of the DEAP bench: writer, reader, scanner, recovery and the run configuration '
                 'they carry. No ROS client library, no analysis.'),
    license='Apache-2.0',
)
