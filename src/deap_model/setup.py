"""ament_python package deap_model: The DEAP film model of the paper (Eqs. 1-9, 12-14, 20): physics, parameters and the identified-model file. numpy and scipy only, no ROS."""

from setuptools import find_packages, setup

package_name = 'deap_model'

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
    description='The DEAP film model of the paper (Eqs. 1-9, 12-14, 20): physics, parameters and the identified-model file. numpy and scipy only, no ROS.',
    license='Apache-2.0',
)
