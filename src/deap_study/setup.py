"""ament_python package deap_study: Robustness studies of the force laws over film, amplifier, loop and gain errors, on Dask, and gains tuned from a bag. Pure Python, no nodes."""

from setuptools import find_packages, setup

package_name = 'deap_study'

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
    description='Robustness studies of the force laws over film, amplifier, loop and gain errors, on Dask, and gains tuned from a bag. Pure Python, no nodes.',
    license='Apache-2.0',
)
